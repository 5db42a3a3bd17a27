"""Translational LMPC of the UAV, eqs. (13)-(18) of the paper.

Model (13), (15). Per axis the translational dynamics (5a) are a double integrator driven by the
inertial force ``u`` that thrust and arm reaction produce together (``u = R F``, eq. 14)::

    m ζ̈ = u - m g e3 + m w,                                                      (13)

with ``w`` (m/s², inertial) the specific-force disturbance of (13), measured or estimated. The state is
``x_m = [x, ẋ, y, ẏ, z, ż]`` and the input ``u = [u_x, u_y, u_z + m g]`` (N) — the whole force, not its
deviation from hover.

Which mass. ``m`` is the UAV body mass ``m_uav``: the arm acts on the UAV only through the
reaction force inside ``F`` (eq. 11), so the force the LMPC plans, ``u = R F``, is what accelerates the UAV
body alone; using the total mass would count the arm's weight twice (once in ``m g``, once in ``F``).
The attitude reference (19)-(21) then picks ``f_z`` so that thrust plus reaction produce ``u``.

Velocity form (16)-(17). With ``Δx_m(k) = x_m(k) - x_m(k-1)`` and ``Δu(k) = u(k) - u(k-1)`` the augmented
state ``x_ζ = [Δx_m; y_m]`` (12,) obeys ``x_ζ(k+1) = A_ζ x_ζ(k) + B_ζ Δu(k) + B_ζ^d ε(k)`` with
``ε = Δw``: gravity and any constant force drop out, which gives the controller integral action.

Cost (18): ``Σ_{i=1..N} |x_ζ(i|k) - x_ζ^r(i)|²_Q + Σ_{i=0..N-1} |Δu(i|k)|²_R``; Q = 10·I_12, R = 0.1·I_3,
N = 8, dt = 0.05 s (Table II). Constraints: the input set U of (18) on u(i|k), i = 0..N-1 — a polyhedral
tilt cone ``|u_x|, |u_y| <= tan(tilt_max)·u_z`` and ``u_z ∈ [force_z_min, force_z_max]`` — and the
velocity bound ``|ẋ|, |ẏ|, |ż| <= vel_max`` of X on the predicted states.

Condensing. The decision variable is ``ΔU = [Δu(0|k); ...; Δu(N-1|k)]`` (3N,). Hessian, prediction and
constraint matrices are built once in ``__init__``; per step one matrix-vector product gives the linear
term and the bound shifts, DAQP is updated in place (:class:`~aeromanip.controllers.qp.DenseQP`).

Discretisation. ``discretization="zoh"`` (default) is the exact zero-order-hold model of the double
integrator (force held over dt, as the cascade applies it), ``B`` rows ``[dt²/2m, dt/m]``; ``"euler"``
is eq. (15) as printed, ``[0, dt/m]``. The exact model makes the measured increments of a
ZOH-driven double integrator consistent with (16) (see the note on the uncontrollable mode below).

Infeasibility. Input constraints alone are always feasible (ΔU is free). With the velocity bounds the
QP can be infeasible (e.g. a gust pushed |v| far above vel_max): the hard QP is tried first (constraints
then hold to solver precision); if it fails, the same QP with softened velocity rows (DAQP soft
constraints, violation penalised by 1/rho_soft) is solved; if that fails too, the shifted previous
plan is used, then the unconstrained finite-horizon LQR law; every fallback command is projected on
the input set, and counted.

Note on LQR. (A_ζ, B_ζ) has one uncontrollable mode at z = 1 per axis (with ``c = Δp - dt(v - Δv) -
(b_p/b_v)Δv``, ``c(k+1) = c(k)`` for every input), so the discrete-time ARE of the augmented model has
no stabilising solution. ``c = 0`` whenever the increments come from the model, and on that invariant
subspace the augmented model is a minimal realisation of ``(x_m, u(k-1))`` with input ``Δu``: the
tests compare the long-horizon LMPC with the LQR of that realisation. The fallback law here is the
first block of the unconstrained minimiser ``-H⁻¹ f`` (the finite-horizon LQR of the same cost).
"""

from __future__ import annotations

import ctypes
import math
import time
from dataclasses import dataclass

import numpy as np

from aeromanip import native
from aeromanip.config import load_config
from aeromanip.controllers.kernels import bind
from aeromanip.controllers.kernels import library as _kernels
from aeromanip.controllers.qp import CompiledDAQP, DenseQP, QPResult, QPStatus, compiled_daqp_supported
from aeromanip.params import Config, TranslationMPCParams

__all__ = ["TranslationalLMPC", "LMPCBuffers", "LMPCInfo", "translational_model", "augment"]

_INF = 1e30


@dataclass(frozen=True)
class LMPCInfo:
    """What one LMPC step did.

    Attributes
    ----------
    solve_time_s : float
        Wall time of the whole step (building the QP data, solving, fallback), s.
    qp_time_s : float
        DAQP's own solve time of the last QP solved, s.
    status : QPStatus
        Status of the QP whose solution was used, or of the last QP tried when falling back.
        ``SOFT_OPTIMAL``: the hard QP was infeasible and the velocity bounds were softened.
    fallback : bool
        True when the command did not come from a QP solution.
    fallback_kind : str
        ``"none"``, ``"shifted"`` (previous plan, shifted), ``"lqr"`` (unconstrained law), or ``"hold"``
        (non-finite data: the previous force was held).
    fallback_count : int
        Fallbacks since the last :meth:`TranslationalLMPC.reset`.
    iterations : int
        Active-set iterations of the QP(s) solved this step.
    predicted : numpy.ndarray
        (N, 6) predicted ``x_m(i|k)``, i = 1..N (m, m/s), for the plan applied.
    inputs : numpy.ndarray
        (N, 3) planned ``u(i|k)``, i = 0..N-1, N.
    """

    solve_time_s: float
    qp_time_s: float
    status: QPStatus
    fallback: bool
    fallback_kind: str
    fallback_count: int
    iterations: int
    predicted: np.ndarray
    inputs: np.ndarray


@dataclass(frozen=True)
class LMPCBuffers:
    """The compiled LMPC's workspace and the arrays it reads and writes, for compiled callers.

    Attributes
    ----------
    workspace : int
        Address of the ``lmpc_ws`` of ``kernels/lmpc.c``.
    qp : int
        Address of the hard QP's ``qp_call`` (``kernels/daqp.c``).
    x : numpy.ndarray
        (6,) the measured ``[x, ẋ, y, ẏ, z, ż]`` the step reads, m and m/s.
    ref : numpy.ndarray
        (N, 6) the horizon reference it reads, m and m/s.
    w : numpy.ndarray
        (3,) the disturbance it reads, m/s².
    u : numpy.ndarray
        (3,) the step's force, N (the caller writes u(k-1) + Δu(0|k) on a solution).
    u_prev : numpy.ndarray
        (3,) u(k-1), N (the caller writes the step's force after it).
    x_prev : numpy.ndarray
        (6,) the last step's state (the caller writes this step's after it).
    plan : numpy.ndarray
        (3 N,) the last plan ΔU kept for the shifted fallback, N.
    du : numpy.ndarray
        (3 N,) the step's plan ΔU, N.
    """

    workspace: int
    qp: int
    x: np.ndarray
    ref: np.ndarray
    w: np.ndarray
    u: np.ndarray
    u_prev: np.ndarray
    x_prev: np.ndarray
    plan: np.ndarray
    du: np.ndarray


def translational_model(
    mass: float, dt: float, discretization: str = "zoh"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete translational model of eqs. (13), (15): ``x(k+1) = A x + B u + B_d w``.

    State order ``[x, ẋ, y, ẏ, z, ż]``. Gravity enters as ``B_d @ [0, 0, -g]``.

    Parameters
    ----------
    mass : float
        Model mass, kg.
    dt : float
        Sampling time, s.
    discretization : {"zoh", "euler"}
        ``"zoh"`` (exact for a held force) or ``"euler"`` (eq. 15 as printed).

    Returns
    -------
    A : numpy.ndarray
        (6, 6) state matrix.
    B : numpy.ndarray
        (6, 3) input matrix, per N.
    B_d : numpy.ndarray
        (6, 3) disturbance matrix, per m/s² of specific force.

    Raises
    ------
    ValueError
        Where ``discretization`` is neither ``"zoh"`` nor ``"euler"``.
    """
    if discretization == "zoh":
        bd = np.array([0.5 * dt * dt, dt])
    elif discretization == "euler":
        bd = np.array([0.0, dt])
    else:
        raise ValueError(f"discretization: expected 'zoh' or 'euler', got {discretization!r}")
    a = np.array([[1.0, dt], [0.0, 1.0]])
    A = np.kron(np.eye(3), a)
    Bd = np.kron(np.eye(3), bd.reshape(2, 1))
    return A, Bd / mass, Bd


def augment(A: np.ndarray, B: np.ndarray, Bd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Δ-augmented model (16)-(17) with C_m = I: state ``[Δx_m; y_m]``, input Δu, disturbance ε = Δw.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) state matrix of the model.
    B : numpy.ndarray
        (n, n_u) input matrix.
    Bd : numpy.ndarray
        (n, n_w) disturbance matrix.

    Returns
    -------
    A_ζ : numpy.ndarray
        (2n, 2n) augmented state matrix.
    B_ζ : numpy.ndarray
        (2n, n_u) augmented input matrix.
    B_ζ^d : numpy.ndarray
        (2n, n_w) augmented disturbance matrix.
    """
    n = A.shape[0]
    Aa = np.block([[A, np.zeros((n, n))], [A, np.eye(n)]])
    return Aa, np.vstack([B, B]), np.vstack([Bd, Bd])


class _Workspace(ctypes.Structure):
    """``lmpc_ws`` of ``lmpc.c`` (the field order is the C struct's)."""

    _fields_ = [(k, ctypes.c_int) for k in ("N", "nf", "nb", "has_w_prev")] + [("g", ctypes.c_double)]
    _fields_ += [
        (k, ctypes.c_void_p)
        for k in (
            "K B_m Bd_m A_m_inv G_traj bu_const bl_const Py Gy S x w ref u_prev x_prev w_prev z fs fref "
            "tmp6 f bu bl pred inputs"
        ).split()
    ]


class TranslationalLMPC:
    """Constrained LMPC of the translational dynamics, eqs. (13)-(18).

    Parameters
    ----------
    cfg : Config, optional
        Configuration (default: the ``paper`` config). Supplies Table II weights
        (``cfg.controller.translation``), gravity and masses.
    params : TranslationMPCParams, optional
        Overrides ``cfg.controller.translation`` (horizon, dt, Q (12,), R (3,), vel_max, tilt_max).
    mass : float, optional
        Model mass, kg; default ``cfg.uam.m_uav`` (see the module docstring: the arm acts through the
        reaction force inside u = R F, so the model mass is the UAV body's).
    force_z_min : float, optional
        Lower bound on the vertical component of u, N. Default ``0.2·mass·g`` (keeps the force cone well
        defined and the thrust positive).
    force_z_max : float, optional
        Upper bound on the vertical component of u, N. Default: the rotors' total thrust at the tilt
        limit minus the weight of the mass the model does not carry:
        ``n_rotors·thrust_max·cos(tilt_max) - (m_total - mass)·g``.
    discretization : {"zoh", "euler"}
        ``"zoh"`` (default) or ``"euler"`` (eq. 15 as printed).
    velocity_from : int, default 1
        First prediction index i whose velocity is bounded, x(i|k) for i = velocity_from..N. Default 1:
        x(1|k) already depends on Δu(0|k). The paper's (18) starts at 2 (x(i+1|k), i >= 1).
    qp_settings : dict, optional
        DAQP settings; default ``primal_tol = 1e-10`` so that hard constraints hold to 1e-9.
    rho_soft : float, default 1e-8
        DAQP reciprocal weight of softened velocity violations (used only after the hard QP fails).
    compiled : bool, optional
        Run each step as one compiled call (``aeromanip/kernels/lmpc.c``: the QP's numbers, the hard
        QP's solve through DAQP's C API, the predictions; default: when
        :func:`aeromanip.native.native_enabled`); the NumPy path is the reference (same numbers to
        round-off). The fallbacks run in Python on either path.

    Notes
    -----
    Call once per control period dt. The increment ``Δx_m(k)`` is the difference of the measured states
    of two successive calls when they are ``dt`` apart; otherwise (first call, irregular call) it is the
    model-consistent one, ``x(k-1) = A⁻¹(x(k) - B u(k-1) - B_d(w - g e3))``.
    """

    def __init__(
        self,
        cfg: Config | None = None,
        *,
        params: TranslationMPCParams | None = None,
        mass: float | None = None,
        force_z_min: float | None = None,
        force_z_max: float | None = None,
        discretization: str = "zoh",
        velocity_from: int = 1,
        qp_settings: dict | None = None,
        rho_soft: float = 1e-8,
        compiled: bool | None = None,
    ):
        cfg = load_config("paper") if cfg is None else cfg
        p = cfg.controller.translation if params is None else params
        self.params = p
        self.N = N = int(p.horizon)
        self.dt = dt = float(p.dt)
        self.g = g = float(cfg.uam.gravity)
        self.mass = m = float(cfg.uam.m_uav if mass is None else mass)
        if m <= 0.0:
            raise ValueError(f"mass: expected a positive number (kg), got {m}")
        rot = cfg.uam.uav.rotors
        tan_t = math.tan(float(p.tilt_max))
        self.force_z_min = 0.2 * m * g if force_z_min is None else float(force_z_min)
        self.force_z_max = (
            rot.count * rot.thrust_max * math.cos(p.tilt_max) - (cfg.uam.m_total - m) * g
            if force_z_max is None
            else float(force_z_max)
        )
        if not 0.0 <= self.force_z_min < self.force_z_max:
            raise ValueError(
                f"force_z_min, force_z_max: expected 0 <= min < max (N), got {self.force_z_min}, "
                f"{self.force_z_max}"
            )
        if not 1 <= velocity_from <= N:
            raise ValueError(f"velocity_from: expected an integer in 1..{N}, got {velocity_from}")
        self.tan_tilt = tan_t
        self.vel_max = float(p.vel_max)

        # --- model (13), (15) and its augmentation (16)-(17) ----------------------------------------
        self.A_m, self.B_m, self.Bd_m = translational_model(m, dt, discretization)
        self.A, self.B, self.Bd = augment(self.A_m, self.B_m, self.Bd_m)
        self._A_m_inv = np.linalg.inv(self.A_m)
        nx, nu = 12, 3

        # --- condensed predictions: X = Φ x_ζ(k) + Γ ΔU + Φ_d ε, X stacked over i = 1..N -----------
        Phi = np.zeros((N * nx, nx))
        Gam = np.zeros((N * nx, N * nu))
        Phid = np.zeros((N * nx, nu))
        Ai = np.eye(nx)  # A^(i-1)
        for i in range(N):
            Phid[i * nx : (i + 1) * nx] = Ai @ self.Bd
            AiB = Ai @ self.B
            for j in range(N - i):  # block (i+j, j) = A^i B  (row i+j is x(i+j+1))
                Gam[(i + j) * nx : (i + j + 1) * nx, j * nu : (j + 1) * nu] = AiB
            Ai = self.A @ Ai
            Phi[i * nx : (i + 1) * nx] = Ai

        # --- cost (18): H = Γ'Q̄Γ + R̄, f = Γ'Q̄(Φ x_ζ + Φ_d ε - X_r) ------------------------------------
        qbar = np.tile(np.asarray(p.Q, dtype=float), N)
        rbar = np.tile(np.asarray(p.R, dtype=float), N)
        G = Gam.T * qbar  # Γ'Q̄, (3N, 12N)
        H = G @ Gam + np.diag(rbar)
        H = 0.5 * (H + H.T)
        self._G_ref = G  # for trajectory references: f -= Γ'Q̄ X_r
        # The same term as a map of the (N, 6) reference r(1..N), X_r(i) = [r(i) - r(i-1); r(i)] with the
        # first increment equal to the second (the compiled step's: half the products of Γ'Q̄ X_r).
        T = np.zeros((N, nx, N, 6))
        for i in range(N):
            T[i, 6:, i] = np.eye(6)
            lo = max(i, 1)  # X_r(0)'s increment is X_r(1)'s
            if N > 1:
                T[i, :6, lo] += np.eye(6)
                T[i, :6, lo - 1] -= np.eye(6)
        self._G_traj = np.ascontiguousarray(G @ T.reshape(N * nx, N * 6))
        # Constant reference X_r = [0; r] at every i: its term is a (3N, 6) matrix on r.
        G_const = G.reshape(N * nu, N, nx).sum(axis=1)[:, 6:]

        # --- constraints ----------------------------------------------------------------------------
        # Input set U per stage (5 rows): ±u_x - tan·u_z <= 0, ±u_y - tan·u_z <= 0, u_z in [min, max].
        Cu = np.array(
            [
                [1.0, 0.0, -tan_t],
                [-1.0, 0.0, -tan_t],
                [0.0, 1.0, -tan_t],
                [0.0, -1.0, -tan_t],
                [0.0, 0.0, 1.0],
            ]
        )
        cu_up = np.array([0.0, 0.0, 0.0, 0.0, self.force_z_max])
        cu_lo = np.array([-_INF, -_INF, -_INF, -_INF, self.force_z_min])
        S = np.kron(np.tril(np.ones((N, N))), np.eye(nu))  # U = 1⊗u(k-1) + S ΔU
        A_u = np.kron(np.eye(N), Cu) @ S
        M_u = np.tile(Cu, (N, 1))  # bound shift from u(k-1)
        # Velocity rows of y_m inside x_ζ(i|k): indices 6 + (1, 3, 5).
        vel_idx = np.array([7, 9, 11])
        rows = np.concatenate([i * nx + vel_idx for i in range(velocity_from - 1, N)])
        A_v = Gam[rows]
        nv = rows.size
        self.n_input_rows, self.n_vel_rows = 5 * N, nv
        A_all = np.vstack([A_u, A_v])
        self._bu_const = np.concatenate([np.tile(cu_up, N), np.full(nv, self.vel_max)])
        self._bl_const = np.concatenate([np.tile(cu_lo, N), np.full(nv, -self.vel_max)])

        # --- one matrix for every per-step number: [f; shift] = K @ [x_ζ; ε; r; u(k-1)] ----------------
        # f = Γ'Q̄Φ x_ζ + Γ'Q̄Φ_d ε - G_const r ;  shift = [M_u u(k-1); Φ_v x_ζ + Φ_dv ε]
        nf, nb = N * nu, A_all.shape[0]
        K = np.zeros((nf + nb, nx + nu + 6 + nu))
        K[:nf, :nx] = G @ Phi
        K[:nf, nx : nx + nu] = G @ Phid
        K[:nf, nx + nu : nx + nu + 6] = -G_const
        K[nf : nf + 5 * N, nx + nu + 6 :] = M_u
        K[nf + 5 * N :, :nx] = Phi[rows]
        K[nf + 5 * N :, nx : nx + nu] = Phid[rows]
        self._K = np.ascontiguousarray(K)
        self._z = np.zeros(K.shape[1])  # [x_ζ; ε; r; u(k-1)]
        self._fs = np.zeros(K.shape[0])  # [f; shift]
        self._nf = nf

        # Predicted y_m(i|k) = Φ_y x_ζ + Φ_dy ε + Γ_y ΔU, and planned inputs U = 1⊗u(k-1) + S ΔU.
        yrows = np.concatenate([i * nx + np.arange(6, 12) for i in range(N)])
        self._Py = np.ascontiguousarray(np.hstack([Phi[yrows], Phid[yrows]]))
        self._Gy = np.ascontiguousarray(Gam[yrows])
        self._S = S

        # Unconstrained law (fallback): ΔU* = -H⁻¹ f; its first block, as a gain on the same z.
        Hinv_f = -np.linalg.solve(H, K[:nf])
        self._K_unc = np.ascontiguousarray(Hinv_f[:nu])
        self._Hinv0 = np.linalg.solve(H, np.eye(nf))[:nu]  # H⁻¹ rows: the trajectory-reference term
        self.H = H

        settings = {"primal_tol": 1e-10} | (qp_settings or {})
        self.qp = DenseQP(H, np.zeros(nf), A_all, self._bu_const, self._bl_const, settings=settings)
        soft = np.zeros(nb, dtype=bool)
        soft[5 * N :] = True
        self.qp_soft = DenseQP(
            H,
            np.zeros(nf),
            A_all,
            self._bu_const,
            self._bl_const,
            soft=soft,
            settings=settings | {"rho_soft": rho_soft},
        )

        # Per-step buffers.
        self._xr_traj = np.zeros((N, nx))  # X_r for trajectory references
        self._fref = np.zeros(nf)
        self._du = np.zeros(nf)  # ΔU applied this step
        self._plan = np.zeros(nf)  # last QP plan (for the shifted fallback)
        self._xprev_model = np.zeros(6)
        self._tmp6 = np.zeros(6)
        self._u_out = np.zeros(3)
        self._hover_w = np.zeros(3)
        self._x_prev, self._u_prev = np.zeros(6), np.zeros(3)
        self._native: _Workspace | None = None
        lib = _kernels() if native.wanted(compiled) and compiled_daqp_supported() else None
        if lib is not None:
            self._bind(lib, nb)
        self.reset()

    @property
    def compiled(self) -> bool:
        """Whether a step runs as the compiled ``lmpc_step`` (else NumPy and DAQP's Python binding)."""
        return self._native is not None

    def _bind(self, lib: ctypes.CDLL, nb: int) -> None:
        """The compiled step's workspace over this object's buffers."""
        N, nf = self.N, self._nf
        self._c_in = {
            "x": np.zeros(6),
            "w": np.zeros(3),
            "ref": np.zeros((N, 6)),
            "w_prev": np.zeros(3),
            "pred": np.zeros((N, 6)),
            "inputs": np.zeros((N, 3)),
        }
        self._c_const = {
            "K": self._K,
            "B_m": np.ascontiguousarray(self.B_m, dtype=float),
            "Bd_m": np.ascontiguousarray(self.Bd_m, dtype=float),
            "A_m_inv": np.ascontiguousarray(self._A_m_inv, dtype=float),
            "G_traj": self._G_traj,
            "bu_const": self._bu_const,
            "bl_const": self._bl_const,
            "Py": self._Py,
            "Gy": self._Gy,
            "S": np.ascontiguousarray(self._S, dtype=float),
        }
        ws = _Workspace(N=N, nf=nf, nb=nb, has_w_prev=0, g=self.g)
        bufs = {"u_prev": self._u_prev, "x_prev": self._x_prev, "z": self._z, "fs": self._fs}
        bufs |= {"fref": self._fref, "tmp6": self._tmp6}
        bufs |= {"f": self.qp.f, "bu": self.qp.bupper, "bl": self.qp.blower}
        bind(ws, self._c_in | self._c_const | bufs)
        self._native = ws
        self._native_ref = ctypes.addressof(ws)
        self._step_c, self._finish_c = lib.lmpc_step, lib.lmpc_finish
        self._compiled_qp = CompiledDAQP(self.qp, lib)
        self._du_ptr = self._du.ctypes.data

    # ------------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the past: previous state, force (back to hover), disturbance and plan."""
        self._t_prev: float | None = None
        self._x_prev[:] = 0.0  # buffers, not rebound: the compiled step holds their addresses
        self._u_prev[:] = (0.0, 0.0, self.mass * self.g)
        self._w_prev: np.ndarray | None = None
        if self._native is not None:
            self._native.has_w_prev = 0
        self._plan_age = self.N  # no plan to shift
        self.fallback_count = 0
        # The solvers forget their working sets too: a reset LMPC gives the numbers of a new one.
        self.qp.reset()
        self.qp_soft.reset()
        if self._native is not None:
            self._compiled_qp.reset()

    @property
    def u_prev(self) -> np.ndarray:
        """(3,) the force u(k-1) of the Δu formulation, N (a copy)."""
        return self._u_prev.copy()

    def project_input(self, u: np.ndarray) -> np.ndarray:
        """Project a force in place on the input set U: u_z clipped first, then u_x, u_y to the cone.

        Parameters
        ----------
        u : numpy.ndarray
            (3,) inertial force, N; overwritten.

        Returns
        -------
        numpy.ndarray
            ``u`` itself.
        """
        u[2] = min(max(u[2], self.force_z_min), self.force_z_max)
        lim = self.tan_tilt * u[2]
        u[0] = min(max(u[0], -lim), lim)
        u[1] = min(max(u[1], -lim), lim)
        return u

    def _qp_numbers(
        self, x: np.ndarray, w: np.ndarray, ref: np.ndarray, traj: bool, incremental: bool
    ) -> None:
        """The NumPy reference of ``lmpc_prepare``: z, then f and the row bounds into the QP's buffers."""
        N, up, z = self.N, self._u_prev, self._z
        # x_ζ(k) = [Δx_m(k); x_m(k)]: measured increment when the last call was one period ago.
        if incremental:
            np.subtract(x, self._x_prev, out=z[:6])
        else:
            # x(k-1) = A⁻¹(x(k) - B u(k-1) - B_d (w - g e3))
            tmp = self._tmp6
            np.subtract(x, self.B_m @ up, out=tmp)
            tmp -= self.Bd_m[:, :2] @ w[:2]
            tmp -= self.Bd_m[:, 2] * (w[2] - self.g)
            np.dot(self._A_m_inv, tmp, out=self._xprev_model)
            np.subtract(x, self._xprev_model, out=z[:6])
        z[6:12] = x
        # ε(k) = w(k) - w(k-1), held (zero) afterwards.
        if self._w_prev is None:
            z[12:15] = 0.0
            self._w_prev = np.array(w, dtype=float)
        else:
            np.subtract(w, self._w_prev, out=z[12:15])
            self._w_prev[:] = w
        if traj:
            z[15:21] = 0.0
            xr = self._xr_traj
            xr[:, 6:] = ref
            np.subtract(ref[1:], ref[:-1], out=xr[1:, :6])
            xr[0, :6] = xr[1, :6] if N > 1 else 0.0
            np.dot(self._G_ref, xr.reshape(-1), out=self._fref)
        else:
            z[15:21] = ref
        z[21:24] = up

        fs = self._fs
        np.dot(self._K, z, out=fs)
        qp, nf = self.qp, self._nf
        f = fs[:nf]
        if traj:
            f -= self._fref
        shift = fs[nf:]
        np.copyto(qp.f, f)
        np.subtract(self._bu_const, shift, out=qp.bupper)
        np.subtract(self._bl_const, shift, out=qp.blower)

    def incremental(self, t: float) -> bool:
        """Whether a step at ``t`` takes the measured increment Δx_m(k) (the last step was one period ago).

        Parameters
        ----------
        t : float
            Time of the step, s.

        Returns
        -------
        bool
            True where x_ζ(k) = [x(k) - x(k-1); x(k)] with the last step's x; False: the model-consistent
            increment (first step, irregular call).
        """
        return self._t_prev is not None and abs(t - self._t_prev - self.dt) <= 1e-9 + 1e-6 * self.dt

    def buffers(self) -> LMPCBuffers:
        """The compiled step's workspace and buffers, for a compiled caller that runs the step itself.

        Returns
        -------
        LMPCBuffers
            The addresses and arrays (see :class:`LMPCBuffers`).

        Raises
        ------
        ValueError
            Where the step is not compiled (:attr:`compiled` False).
        """
        if self._native is None:
            raise ValueError("compiled: the LMPC's buffers exist only on its compiled path")
        c = self._c_in
        return LMPCBuffers(
            workspace=self._native_ref,
            qp=self._compiled_qp.address,
            x=c["x"],
            ref=c["ref"],
            w=c["w"],
            u=self._u_out,
            u_prev=self._u_prev,
            x_prev=self._x_prev,
            plan=self._plan,
            du=self._du,
        )

    def predictions(self, z: np.ndarray, du: np.ndarray, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The predictions of a plan: y_m(i|k) = Φ_y x_ζ(k) + Φ_dy ε(k) + Γ_y ΔU, U = 1⊗u(k-1) + S ΔU.

        Parameters
        ----------
        z : numpy.ndarray
            (15,) ``[x_ζ(k); ε(k)]`` of the step.
        du : numpy.ndarray
            (3 N,) the plan ΔU, N.
        u_prev : numpy.ndarray
            (3,) u(k-1) of the step, N.

        Returns
        -------
        predicted : numpy.ndarray
            (N, 6) ``x_m(i|k)``, i = 1..N, m and m/s.
        inputs : numpy.ndarray
            (N, 3) ``u(i|k)``, i = 0..N-1, N.
        """
        N = self.N
        return (self._Py @ z + self._Gy @ du).reshape(N, 6), (self._S @ du).reshape(N, 3) + u_prev

    def solved(self, t: float) -> None:
        """Bookkeeping of a step a compiled caller ran to a solution of the hard QP (its plan, force and
        state already written to :meth:`buffers`): the step's time, a fresh plan.

        Parameters
        ----------
        t : float
            Time of the step, s.
        """
        self._t_prev = float(t)
        self._plan_age = 0

    def unsolved(self, t0: float, t: float, flag: int) -> tuple[np.ndarray, LMPCInfo]:
        """The rest of a step a compiled caller ran whose hard QP gave no solution (``lmpc_step`` returned
        ``flag``): the softened QP, the fallbacks, the bookkeeping, as :meth:`__call__`.

        Parameters
        ----------
        t0 : float
            ``time.perf_counter()`` at the step's start, s.
        t : float
            Time of the step, s.
        flag : int
            What ``lmpc_step`` returned.

        Returns
        -------
        u_star : numpy.ndarray
            (3,) commanded force, N (a new array; also in :attr:`LMPCBuffers.u`).
        info : LMPCInfo
            What the step did.
        """
        res = self._compiled_qp.result(flag)
        return self._complete(t0, t, self._c_in["x"], res, res.status.ok, True)

    def __call__(
        self,
        t: float,
        x: np.ndarray,
        ref: np.ndarray,
        u_prev: np.ndarray | None = None,
        disturbance: np.ndarray | None = None,
    ) -> tuple[np.ndarray, LMPCInfo]:
        """One LMPC step.

        Parameters
        ----------
        t : float
            Time, s.
        x : numpy.ndarray
            (6,) measured ``[x, ẋ, y, ẏ, z, ż]`` (m, m/s), inertial.
        ref : numpy.ndarray
            (6,) constant reference of ``x_m`` over the horizon, or (N, 6) reference of x_m(i|k),
            i = 1..N. Its increments ``r(i) - r(i-1)`` are the reference of Δx_m (zero when constant;
            the first increment of a trajectory is taken equal to the second).
        u_prev : numpy.ndarray, optional
            (3,) force actually applied over the last period, N (default: the last output).
        disturbance : numpy.ndarray, optional
            (3,) specific-force disturbance w of (13), m/s², held over the horizon.

        Returns
        -------
        u_star : numpy.ndarray
            (3,) commanded inertial force u(0|k) = [u_x, u_y, u_z + m g], N (a new array).
        info : LMPCInfo
            What the step did.
        """
        t0 = time.perf_counter()
        N = self.N
        x = np.asarray(x, dtype=float)
        if u_prev is not None:
            self._u_prev[:] = u_prev
        w = self._hover_w if disturbance is None else np.asarray(disturbance, dtype=float)

        ref = np.asarray(ref, dtype=float)
        traj = ref.ndim == 2
        if ref.shape != ((N, 6) if traj else (6,)):
            raise ValueError(f"ref: expected shape (6,) or ({N}, 6), got {ref.shape}")
        incremental = self.incremental(t)
        qp = self.qp
        if self._native is not None:
            c = self._c_in
            c["x"][:] = x
            c["w"][:] = w
            if traj:
                c["ref"][:] = ref
            else:
                c["ref"][0] = ref
            # The QP's numbers, the hard QP's solve and, on a solution, the predictions: one call.
            flag = self._step_c(self._native_ref, self._compiled_qp.address, incremental, traj, self._du_ptr)
            res = self._compiled_qp.result(flag)
            finished = res.status.ok
        else:
            self._qp_numbers(x, w, ref, traj, incremental)
            res = qp.solve() if qp.update(f_changed=True, bounds_changed=True) else None
            finished = False

        return self._complete(t0, t, x, res, finished, traj)

    def _complete(
        self, t0: float, t: float, x: np.ndarray, res: QPResult | None, finished: bool, traj: bool
    ) -> tuple[np.ndarray, LMPCInfo]:
        """The step after the hard QP's solve: the softened QP and the fallbacks where it failed, the
        command, the predictions of the plan applied, the bookkeeping and the step's info (``finished``:
        the compiled step already wrote the plan and its predictions)."""
        N, nf, up, z, qp = self.N, self._nf, self._u_prev, self._z, self.qp
        kind = "none"
        iterations = 0
        qp_time = 0.0
        status = QPStatus.INVALID_DATA
        if res is not None:
            status, iterations, qp_time = res.status, res.iterations, res.solve_time
        if not status.ok and status != QPStatus.NONFINITE:
            # Hard velocity bounds infeasible (or a solver failure): soften them.
            qs = self.qp_soft
            if qs.update(f=qp.f, bupper=qp.bupper, blower=qp.blower):
                res = qs.solve()
                status, qp_time = res.status, res.solve_time
                iterations += res.iterations
                if status == QPStatus.OPTIMAL:
                    status = QPStatus.SOFT_OPTIMAL  # the softened problem was needed
        du = self._du
        if status.ok:
            if not finished:
                np.copyto(du, res.x)
            np.copyto(self._plan, du)
            self._plan_age = 0
        else:
            self._plan_age += 1
            du[:] = 0.0
            if self._plan_age < N:
                kind = "shifted"
                k = self._plan_age * 3
                du[: nf - k] = self._plan[k:]
            else:
                kind = "lqr"
                np.dot(self._K_unc, z, out=du[:3])
                if traj:
                    du[:3] += self._Hinv0 @ self._fref
            self.fallback_count += 1

        u = self._u_out
        np.add(up, du[:3], out=u)
        if kind != "none":
            self.project_input(u)
            if not np.isfinite(u).all():
                kind = "hold"
                u[:] = up if np.isfinite(up).all() else (0.0, 0.0, self.mass * self.g)
            du[:3] = u - up

        # Predictions for the plan applied.
        if self._native is not None:
            if not finished or kind != "none":
                self._finish_c(self._native_ref, self._du_ptr)
            pred, inputs = self._c_in["pred"].copy(), self._c_in["inputs"].copy()
        else:
            pred, inputs = self.predictions(z[:15], du, up)

        # Remember for the next step.
        self._t_prev = float(t)
        self._x_prev[:] = x
        u_star = u.copy()
        self._u_prev[:] = u
        info = LMPCInfo(
            solve_time_s=time.perf_counter() - t0,
            qp_time_s=qp_time,
            status=status,
            fallback=kind != "none",
            fallback_kind=kind,
            fallback_count=self.fallback_count,
            iterations=iterations,
            predicted=pred,
            inputs=inputs,
        )
        return u_star, info
