"""The attitude loop's step as one compiled call (``attitude_step`` of ``aeromanip/kernels/loops.c``).

It advances the rotor-lag model by the period that ended (the torque commanded last, through the plant's
allocation, saturating where it must), runs the offset monitor's check, evaluates
the reaction's torque decomposition (the model's generated C function, called through its address), the
LPV model along the horizon, the rate monitor of θ and the measured ω's containment in the previous
one-step tube, writes the MPC's state, reference and input box, and runs the tube MPC's
``tube_prepare``, then DAQP's solve (its C API) and ``tube_finish``.
:class:`~aeromanip.controllers.attitude.loop.AttitudeTubeMPC` uses it where every piece is compiled; its
stage-by-stage Python is the reference (tests/unit/test_loop_kernels.py)."""

from __future__ import annotations

import ctypes

import numpy as np

from aeromanip.controllers.actuators import ActuatorLag
from aeromanip.controllers.kernels import bind, library, loop_step_supported
from aeromanip.controllers.monitors import OffsetMonitor
from aeromanip.controllers.tube.kernel import OffsetMonitorFields
from aeromanip.controllers.tube.mpc import TubeLPVMPC
from aeromanip.modelling import UAMModel
from aeromanip.plant.allocation import Allocator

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
    _fields_ += [(k, ctypes.c_int) for k in ("lag_mode", "n_rot")]
    _fields_ += [(k, ctypes.c_double) for k in ("lag_a", "f_z_cmd", "t_min", "t_max")]
    _fields_ += [(k, _P) for k in ("alloc_P", "alloc_A", "alloc_work", "alloc_given", "tau_cmd")]
    _fields_ += [("offsets", OffsetMonitorFields)]
    _fields_ += [("plan_domega", _P), ("tau_now", _P), ("settle_pending", ctypes.c_int), ("sample", _P)]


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
    lag : ActuatorLag or None
        The rotor lag of the design (None: no lag state).
    rate_bound : numpy.ndarray
        (18,) per-step bounds of θ's change.
    tau_max : numpy.ndarray
        (3,) half-widths of the torque box, N·m.
    allocator : Allocator or None, optional
        The rotor plant's allocation, through which the lag model runs on the commanded torque; with a lag,
        the call advances the lag model itself (:data:`~aeromanip.controllers.tube.kernel.LOOP_LAG_SATURATED`
        where the allocation saturates). None: the caller advances it.
    offsets : OffsetMonitor or None, optional
        The loop's offset monitor, whose check the call runs (dq against the assumed q̈); None: none.

    Attributes
    ----------
    offset : numpy.ndarray
        (3,) τ̄ of the last call, N·m (rewritten by every call).
    theta : numpy.ndarray
        (18,) θ of the last call.
    tau_act : numpy.ndarray
        (3,) the lag model's torque, N·m.
    tau_cmd : numpy.ndarray
        (3,) the torque commanded last, which the lag model's step reads (the caller writes it), N·m.
    plan_domega : numpy.ndarray
        (3,) the plan's ω̇ over the coming period, (ω̃(1|k) − ω̃(0|k))/dt, rad/s², written by a call that
        returns :data:`~aeromanip.controllers.tube.kernel.LOOP_PLAN_RATES` (its plan final).
    tau_now : numpy.ndarray
        (3,) that plan's torque ũ(0|k) − τ̄, N·m, written by the same calls.
    sample : numpy.ndarray
        (10,) the row of :class:`~aeromanip.controllers.monitors.TubeSample` at the measured ω, written by
        a call with a tube and a previous plan.
    """

    def __init__(
        self,
        model: UAMModel,
        mpc: TubeLPVMPC,
        dt: float,
        lag: ActuatorLag | None,
        rate_bound: np.ndarray,
        tau_max: np.ndarray,
        allocator: Allocator | None = None,
        offsets: OffsetMonitor | None = None,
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
            "tau_cmd": np.zeros(3),
            "tau_now": np.zeros(3),
            "sample": np.zeros(10),
            "plan_domega": np.zeros(3),
            "alloc_P": np.zeros((1, 4)) if allocator is None else np.ascontiguousarray(allocator.P),
            "alloc_A": np.zeros((4, 1)) if allocator is None else np.ascontiguousarray(allocator.A),
            "alloc_given": np.zeros(3),
        }
        b["alloc_work"] = np.zeros(3 * b["alloc_P"].shape[0])
        ws = _Workspace(n_l=n_l, has_theta=0, dt=float(dt), c_lag=0.0 if lag is None else float(lag.c))
        ws.terms = fn.address
        if lag is not None and allocator is not None:
            ws.lag_mode, ws.n_rot, ws.lag_a = 1, b["alloc_P"].shape[0], float(lag.a)
            ws.t_min, ws.t_max = float(allocator.t_min), float(allocator.t_max)
        bind(ws, b)
        self._monitor_buffers = ws.offsets.setup(offsets, n_l)
        self._ws = ws
        self._args = (ctypes.addressof(ws), mpc.workspace_address, mpc.qp_address)
        self._c = lib.attitude_step
        self._settle_c = lib.attitude_settle
        self._q, self._dq, self._ddq = b["q"], b["dq"], b["ddq"]
        self._omega, self._omega_ref, self.tau_act = b["omega"], b["omega_ref"], b["tau_act"]
        self.offset, self.theta, self._settled = b["offset"], b["theta"], b["settled"]
        self.tau_cmd, self.plan_domega, self.tau_now = b["tau_cmd"], b["plan_domega"], b["tau_now"]
        self.sample = b["sample"]
        self._tau_in = np.zeros(3)
        self._settle_args = (self._args[0], self._ddq.ctypes.data, self._tau_in.ctypes.data)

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
        """Forget the previous θ and the offset monitor's past (the next call checks neither)."""
        self._ws.has_theta = 0
        self._ws.settle_pending = 0
        self._ws.offsets.forget()

    @property
    def address(self) -> int:
        """Address of the workspace (for the arm's step that settles this loop's torque)."""
        return self._args[0]

    def settled_torque(self) -> np.ndarray:
        """The torque the last settle step wrote (here or in the arm's step), N·m (a new (3,) array)."""
        return self._settled.copy()

    @property
    def lag_mode(self) -> bool:
        """Whether the call advances the lag model itself."""
        return bool(self._ws.lag_mode)

    def __call__(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        ddq: np.ndarray,
        omega: np.ndarray,
        f_z: float,
        omega_ref: np.ndarray,
        f_z_cmd: float = 0.0,
    ) -> int:
        """One period's step up to the plan. What is left is
        :meth:`~aeromanip.controllers.tube.TubeLPVMPC.complete`'s.

        With :attr:`lag_mode`, the call first advances the lag model (:attr:`tau_act`) by the period of
        :attr:`tau_cmd` at ``f_z_cmd`` that ended, through the allocation; where that allocation is not
        the pseudo-inverse's by 1e-9 N it takes the saturating branch and returns ``LOOP_LAG_SATURATED``
        too. Without it, :attr:`tau_act` is read as the caller wrote it.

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
        f_z_cmd : float, default 0.0
            The thrust commanded with :attr:`tau_cmd`, N (read with :attr:`lag_mode`).

        Returns
        -------
        int
            :data:`~aeromanip.controllers.tube.kernel.LOOP_SINGULAR`, ``LOOP_RATE``,
            ``LOOP_OFFSET_CHECKED``, ``LOOP_OFFSET``, or-ed with the tube MPC's prepare flags shifted by
            ``LOOP_TUBE_SHIFT`` and its solve flags (``SOLVE_OK``, ...) shifted by ``LOOP_SOLVE_SHIFT``, and
            ``LOOP_LAG_SATURATED``.
        """
        self._q[:] = q
        self._dq[:] = dq
        self._ddq[:] = ddq
        self._omega[:] = omega
        self._omega_ref[:] = omega_ref
        ws = self._ws
        ws.f_z, ws.f_z_cmd = f_z, f_z_cmd
        return self._c(*self._args)

    def settle(self, ddq: np.ndarray, gain: float, tau: np.ndarray) -> np.ndarray:
        """The settle step's torque (after this period's call): ``tau + gain (τ̄_old − τ̄(ddq))``, clipped
        to the torque box; the offset monitor assumes ``ddq`` from now on.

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
        ws, ddq_in, tau_in = self._settle_args
        self._settle_c(ws, ddq_in, gain, tau_in)
        return self.settled_torque()
