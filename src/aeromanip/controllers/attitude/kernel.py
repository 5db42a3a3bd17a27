"""The attitude loop's step as one compiled call (``attitude_step`` of ``aeromanip/kernels/loops.c``).

It evaluates the reaction's torque decomposition (the model's generated C function, called through its
address), the LPV model along the horizon, the rate monitor of θ and the measured ω's containment in the
previous one-step tube, writes the MPC's state, reference and input box, and runs the tube MPC's
``tube_prepare``, then DAQP's solve (its C API) and ``tube_finish``.
:class:`~aeromanip.controllers.attitude.loop.AttitudeTubeMPC` uses it where every piece is compiled; its
stage-by-stage Python is the reference (tests/unit/test_loop_kernels.py)."""

from __future__ import annotations

import ctypes

import numpy as np

from aeromanip.controllers.kernels import bind, library, loop_step_supported
from aeromanip.controllers.tube.mpc import TubeLPVMPC
from aeromanip.modelling import UAMModel

__all__ = ["AttitudePrepare"]

_P = ctypes.c_void_p


class _Workspace(ctypes.Structure):
    """``attitude_ws`` of ``loops.c`` (the field order is the C struct's)."""

    _fields_ = [("n_l", ctypes.c_int), ("has_theta", ctypes.c_int)]
    _fields_ += [(k, ctypes.c_double) for k in ("dt", "c_lag", "f_z")]
    _fields_ += [
        (k, _P)
        for k in (
            "terms fn_in fn_out uav inertia rate_bound tau_max q dq ddq omega omega_ref tau_act omegas "
            "theta theta_prev offset settled"
        ).split()
    ]


class AttitudePrepare:
    """``attitude_step`` bound to one loop's buffers.

    Parameters
    ----------
    model : UAMModel
        The UAM model; its ``reaction_torque_terms`` must be compiled C.
    mpc : TubeLPVMPC
        The loop's MPC, with its fused step (:attr:`TubeLPVMPC.fused`).
    dt : float
        The loop's period, s.
    lag_c : float or None
        The rotor-lag share c of the design (None: no lag state).
    rate_bound : numpy.ndarray
        (18,) per-step bounds of θ's change.
    tau_max : numpy.ndarray
        (3,) half-widths of the torque box, N·m.

    Attributes
    ----------
    offset : numpy.ndarray
        (3,) τ̄ of the last call, N·m (rewritten by every call).
    theta : numpy.ndarray
        (18,) θ of the last call.
    tau_act : numpy.ndarray
        (3,) the lag model's torque the call reads (the loop advances it before each call), N·m.
    """

    def __init__(
        self,
        model: UAMModel,
        mpc: TubeLPVMPC,
        dt: float,
        lag_c: float | None,
        rate_bound: np.ndarray,
        tau_max: np.ndarray,
    ):
        if not self.supported(model, mpc):
            raise ValueError(
                "model, mpc: the compiled attitude step needs compiled model functions and kernels"
            )
        fn, lib = model.generated("reaction_torque_terms"), library()
        n_in, n_out = fn.sizes
        uam, N, n_l = model.uam, mpc.N, model.n
        self._fn = fn  # keeps the generated library loaded
        self._buffers = b = {
            "fn_in": np.zeros(n_in),
            "fn_out": np.zeros(n_out),
            "uav": np.ascontiguousarray(np.stack([model.uav_M_c, model.uav_M_s]), dtype=float),
            "inertia": np.ascontiguousarray(uam.uav.inertia, dtype=float),
            "rate_bound": np.ascontiguousarray(rate_bound, dtype=float),
            "tau_max": np.ascontiguousarray(tau_max, dtype=float),
            "q": np.zeros(n_l),
            "dq": np.zeros(n_l),
            "ddq": np.zeros(n_l),
            "omega": np.zeros(3),
            "omega_ref": np.zeros(3),
            "tau_act": np.zeros(3),
            "omegas": np.zeros((N, 3)),
            "theta": np.zeros(18),
            "theta_prev": np.zeros(18),
            "offset": np.zeros(3),
            "settled": np.zeros(3),
        }
        ws = _Workspace(n_l=n_l, has_theta=0, dt=float(dt), c_lag=0.0 if lag_c is None else float(lag_c))
        ws.terms = fn.address
        bind(ws, b)
        self._ws = ws
        self._args = (ctypes.addressof(ws), mpc.workspace_address, mpc.qp_address)
        self._c = lib.attitude_step
        self._settle_c = lib.attitude_settle
        self._q, self._dq, self._ddq = b["q"], b["dq"], b["ddq"]
        self._omega, self._omega_ref, self.tau_act = b["omega"], b["omega_ref"], b["tau_act"]
        self.offset, self.theta, self._settled = b["offset"], b["theta"], b["settled"]
        self._tau_in = np.zeros(3)

    @staticmethod
    def supported(model: UAMModel, mpc: TubeLPVMPC) -> bool:
        """Whether this class can be built (:func:`~aeromanip.controllers.kernels.loop_step_supported`
        with the model's ``reaction_torque_terms``).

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
        return loop_step_supported(model, "reaction_torque_terms", mpc)

    def reset(self) -> None:
        """Forget the previous θ (the next call's rate check is skipped)."""
        self._ws.has_theta = 0

    def __call__(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        ddq: np.ndarray,
        omega: np.ndarray,
        f_z: float,
        omega_ref: np.ndarray,
    ) -> int:
        """One period's step up to the plan; the lag state's torque is read from :attr:`tau_act` (write
        it first). What is left is :meth:`~aeromanip.controllers.tube.TubeLPVMPC.complete`'s.

        Parameters
        ----------
        q : numpy.ndarray
            (n_l,) joint angles, rad.
        dq : numpy.ndarray
            (n_l,) joint rates, rad/s.
        ddq : numpy.ndarray
            (n_l,) the joint accelerations τ̄ is evaluated at, rad/s².
        omega : numpy.ndarray
            (3,) measured body rates, rad/s.
        f_z : float
            Collective thrust, N.
        omega_ref : numpy.ndarray
            (3,) the body-rate reference, rad/s.

        Returns
        -------
        int
            :data:`~aeromanip.controllers.tube.kernel.LOOP_SINGULAR`, ``LOOP_RATE``, ``LOOP_INSIDE``,
            or-ed with the tube MPC's prepare flags shifted by ``LOOP_TUBE_SHIFT`` and its solve flags
            (``SOLVE_OK``, ...) shifted by ``LOOP_SOLVE_SHIFT``.
        """
        self._q[:] = q
        self._dq[:] = dq
        self._ddq[:] = ddq
        self._omega[:] = omega
        self._omega_ref[:] = omega_ref
        self._ws.f_z = f_z
        return self._c(*self._args)

    def settle(self, ddq: np.ndarray, gain: float, tau: np.ndarray) -> np.ndarray:
        """The settle step's torque (after this period's call): ``tau + gain (τ̄_old − τ̄(ddq))``, clipped
        to the torque box.

        Parameters
        ----------
        ddq : numpy.ndarray
            (n_l,) the arm's planned joint acceleration for the period, rad/s².
        gain : float
            1 / (1 − c) of the lag (1 without it).
        tau : numpy.ndarray
            (3,) the torque of this period's call, N·m.

        Returns
        -------
        numpy.ndarray
            (3,) the settled torque, N·m (a new array).
        """
        self._ddq[:] = ddq
        self._tau_in[:] = tau
        self._settle_c(self._args[0], self._ddq.ctypes.data, gain, self._tau_in.ctypes.data)
        return self._settled.copy()
