"""The arm loop's step as one compiled call (``arm_step`` of ``aeromanip/kernels/loops.c``).

It runs the offset monitor's check, evaluates the arm terms M, C, G, Q, T (the model's generated C function,
called through its address), the symplectic LPV model (41) frozen over the horizon, the rate monitor of φ
and the measured state's containment in the previous one-step tube, writes the MPC's state, reference and
input box, and runs the tube MPC's
``tube_prepare``, then DAQP's solve (its C API) and ``tube_finish``.
:class:`~aeromanip.controllers.arm.loop.ArmTubeMPC` uses it where every piece is compiled; its stage-by-stage
Python is the reference (tests/unit/test_loop_kernels.py)."""

from __future__ import annotations

import ctypes
from typing import TYPE_CHECKING

import numpy as np

from aeromanip.controllers.kernels import bind, library, loop_step_supported
from aeromanip.controllers.monitors import OffsetMonitor
from aeromanip.controllers.tube.kernel import OffsetMonitorFields
from aeromanip.controllers.tube.mpc import TubeLPVMPC
from aeromanip.modelling import UAMModel

if TYPE_CHECKING:
    from aeromanip.controllers.attitude.kernel import AttitudePrepare

__all__ = ["ArmPrepare"]

_P = ctypes.c_void_p


class _Workspace(ctypes.Structure):
    """``arm_ws`` of ``loops.c`` (the field order is the C struct's)."""

    _fields_ = [(k, ctypes.c_int) for k in ("n_l", "has_phi", "fixed_base")]
    _fields_ += [(k, ctypes.c_double) for k in ("dt", "s_q", "f_z", "f_rest")]
    _fields_ += [
        (k, _P)
        for k in "terms fn_in fn_out rate_bound tau_max q dq omega domega q_ref dq_ref phi phi_prev T".split()
    ]
    _fields_ += [("offsets", OffsetMonitorFields)]
    _fields_ += [("plan_ddq", _P), ("plan_rows", ctypes.c_int)]
    _fields_ += [("settle", _P), ("settle_gain", ctypes.c_double), ("tau", _P), ("sample", _P)]


class ArmPrepare:
    """``arm_step`` bound to one loop's buffers.

    Parameters
    ----------
    model : UAMModel
        The UAM model; its ``arm_terms`` must be compiled C.
    mpc : TubeLPVMPC
        The loop's MPC, with its fused step (:attr:`TubeLPVMPC.fused`).
    dt : float
        The loop's period, s.
    fixed_base : bool
        Evaluate the fixed-base model (ω = ω̇ = 0, f_z the weight) whatever the signals.
    rate_bound : numpy.ndarray
        (3 n²,) per-step bounds of φ's change.
    tau_max : numpy.ndarray
        (n,) joint torque limits, N·m.
    offsets : OffsetMonitor or None, optional
        The loop's offset monitor, whose check the call runs (ω against the assumed ω̇); None: none.

    Attributes
    ----------
    T : numpy.ndarray
        (n,) the input offset T of the last call, N·m (rewritten by every call).
    phi : numpy.ndarray
        (3 n²,) φ of the last call.
    plan_ddq : numpy.ndarray
        (min(2, N), n) the plan's accelerations (q̃̇(i+1|k) − q̃̇(i|k))/dt, rad/s², written by a call that
        returns :data:`~aeromanip.controllers.tube.kernel.LOOP_PLAN_RATES` (its plan final).
    tau : numpy.ndarray
        (n,) that plan's joint torque ũ(0|k) + T clipped to ±τ_max, N·m, written by the same calls.
    sample : numpy.ndarray
        (6 n + 1,) the row of :class:`~aeromanip.controllers.monitors.TubeSample` at the measured state,
        written by a call with a tube and a previous plan.
    """

    def __init__(
        self,
        model: UAMModel,
        mpc: TubeLPVMPC,
        dt: float,
        fixed_base: bool,
        rate_bound: np.ndarray,
        tau_max: np.ndarray,
        offsets: OffsetMonitor | None = None,
    ):
        if not self.supported(model, mpc):
            raise ValueError("model, mpc: the compiled arm step needs compiled model functions and kernels")
        fn, lib = model.generated("arm_terms"), library()
        n_in, n_out = fn.sizes
        n, uam = model.n, model.uam
        self._fn = fn  # keeps the generated library loaded
        self._buffers = b = {
            "fn_in": np.zeros(n_in),
            "fn_out": np.zeros(n_out),
            "rate_bound": np.ascontiguousarray(rate_bound, dtype=float),
            "tau_max": np.ascontiguousarray(tau_max, dtype=float),
            **{k: np.zeros(n) for k in ("q", "dq", "q_ref", "dq_ref", "T")},
            "omega": np.zeros(3),
            "domega": np.zeros(3),
            "phi": np.zeros(3 * n * n),
            "phi_prev": np.zeros(3 * n * n),
            "plan_ddq": np.zeros((min(2, mpc.N), n)),
            "tau": np.zeros(n),
            "sample": np.zeros(6 * n + 1),
        }
        ws = _Workspace(n_l=n, has_phi=0, fixed_base=int(fixed_base), dt=float(dt), s_q=float(dt) ** 2)
        ws.f_rest = uam.m_total * uam.gravity  # the fixed base's proper acceleration g e3
        ws.terms = fn.address
        ws.plan_rows = b["plan_ddq"].shape[0]
        bind(ws, b)
        self._monitor_buffers = ws.offsets.setup(offsets, 3)
        self._ws = ws
        self._args = (ctypes.addressof(ws), mpc.workspace_address, mpc.qp_address)
        self._c = lib.arm_step
        self._in = tuple(b[k] for k in ("q", "dq", "omega", "domega", "q_ref", "dq_ref"))
        self.T, self.phi, self.plan_ddq, self.tau = b["T"], b["phi"], b["plan_ddq"], b["tau"]
        self.sample = b["sample"]
        self._settled_loop = None

    def settle_attitude(self, attitude: AttitudePrepare, gain: float) -> None:
        """Run the cascade's settle step in each call: once the call's plan is final, the attitude's torque
        of the period (where its own call's plan was final) settled on the plan's q̈ over the period,
        (q̃̇(1|k) − q̇(k))/dt, as :meth:`AttitudePrepare.settle` does; the call then returns
        :data:`~aeromanip.controllers.tube.kernel.LOOP_SETTLED`. Only for loops that both run every
        period, the attitude's first.

        Parameters
        ----------
        attitude : AttitudePrepare
            The attitude loop's compiled step.
        gain : float
            1 / (1 − c) of the attitude's lag (1 without it).
        """
        self._settled_loop = attitude  # keeps its workspace alive
        self._ws.settle, self._ws.settle_gain = attitude.address, float(gain)

    @staticmethod
    def supported(model: UAMModel, mpc: TubeLPVMPC) -> bool:
        """Whether this class can be built (:func:`~aeromanip.controllers.kernels.loop_step_supported`
        with the model's ``arm_terms``).

        Parameters
        ----------
        model : UAMModel
            The UAM model.
        mpc : TubeLPVMPC
            The loop's MPC.

        Returns
        -------
        bool
            True where the compiled step can be built.
        """
        return loop_step_supported(model, "arm_terms", mpc)

    def reset(self) -> None:
        """Forget the previous φ and the offset monitor's past (the next call checks neither)."""
        self._ws.has_phi = 0
        self._ws.offsets.forget()

    def __call__(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        omega: np.ndarray,
        domega: np.ndarray,
        f_z: float,
        q_ref: np.ndarray,
        dq_ref: np.ndarray,
    ) -> int:
        """One period's step up to the plan (what is left is
        :meth:`~aeromanip.controllers.tube.TubeLPVMPC.complete`'s).

        Parameters
        ----------
        q : numpy.ndarray
            (n,) joint angles, rad.
        dq : numpy.ndarray
            (n,) joint rates, rad/s.
        omega : numpy.ndarray
            (3,) body rates, rad/s.
        domega : numpy.ndarray
            (3,) the body angular acceleration the terms take, rad/s².
        f_z : float
            Collective thrust, N.
        q_ref : numpy.ndarray
            (n,) the joint angle reference, rad.
        dq_ref : numpy.ndarray
            (n,) the joint rate reference, rad/s.

        Returns
        -------
        int
            As :class:`~aeromanip.controllers.attitude.kernel.AttitudePrepare` returns them.
        """
        for buf, v in zip(self._in, (q, dq, omega, domega, q_ref, dq_ref)):
            buf[:] = v
        self._ws.f_z = f_z
        return self._c(*self._args)
