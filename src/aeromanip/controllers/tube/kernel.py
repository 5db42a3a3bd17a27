"""The per-step arithmetic of the tube LPV-MPC: prediction matrices, reachable tube, margins, QP data.

:class:`~aeromanip.controllers.tube.TubeLPVMPC` does, every step, a few dozen products of matrices of a
few rows (attitude: N = 4, n = m = 3; arm: N = 5, n = 6, m = 3). In NumPy each product costs its ~1 µs
of dispatch, not its arithmetic, and inside the closed loop (cold caches) two to three times that. This
module does the same arithmetic in one C function per stage (``aeromanip/kernels/tube.c``, compiled on
first use, see :mod:`aeromanip.controllers.kernels`), with the NumPy implementation kept as the reference
and as the fallback without a compiler (``AEROMANIP_NATIVE=0``). The two agree to round-off
(tests/unit/test_tube_kernel.py); they sum in different orders, so not bit for bit. :class:`FusedStep`
runs the stages, DAQP's solve and the plan of one step as a single compiled call (``tube_step.c``,
``loops.c``), which is what the MPC uses where everything compiles.

The quantities, for x̃(i+1) = A(i) x̃(i) + B(i) ũ(i), i = 0..N-1, and the ancillary gain K:

* prediction (eq. 31 stacked): x̃(1..N) = Φ x + Γ U, U = ũ(0..N-1);
* tube (35): R(0) = {0}, R(i+1) = A_K(i) R(i) ⊕ W(i), A_K(i) = A(i) + B(i) K, boxes W(i) given by their
  half-widths; R(i) as zonotope generators G(i) (n × N n);
* margins (36): ``hull(i)`` = half-widths of the interval hull of R(i), i = 0..N; ``u_margin(i)`` = the
  support of K R(i) along each input axis, i = 0..N-1;
* QP data (38), condensed: H = 2 (Γᵀ Q̄ Γ + R̄), f = 2 Γᵀ Q̄ (Φ x − r), Q̄ = blkdiag(Q, .., Q, P),
  R̄ = blkdiag(R, .., R), and the free response Φ x.
"""

from __future__ import annotations

import ctypes

import numpy as np

from aeromanip import native
from aeromanip.controllers.kernels import bind
from aeromanip.controllers.kernels import library as _kernels
from aeromanip.controllers.qp import CompiledDAQP, DenseQP
from aeromanip.sets.polytope import inner_box

__all__ = ["FusedStep", "TerminalCut", "TubeKernel"]


_P = ctypes.c_void_p
_I = ctypes.c_int


def _ptr(a: np.ndarray) -> int:
    """The address of ``a``'s data, as the C functions take it."""
    return a.ctypes.data


#: Flags of the fused step (``tube_step.c``).
PREPARE_CLAMPED, PREPARE_EMPTY, PREPARE_ASSUMED = 1, 2, 4
FINISH_TERMINAL_UNMET, FINISH_LEFT_ASSUMED = 1, 2
#: Flags of the compiled solve (``loops.c``: ``tube_solve``).
SOLVE_OK, SOLVE_TERMINAL_UNMET, SOLVE_LEFT_ASSUMED = 1, 2, 4
#: Flags of the loops' compiled steps (``loops.c``); the tube MPC's prepare flags follow, shifted by
#: LOOP_TUBE_SHIFT, then its solve flags, shifted by LOOP_SOLVE_SHIFT (4 is free: the measured state's
#: containment in the previous tube is the call's tube sample, ``TubeSample.inside``).
LOOP_SINGULAR, LOOP_RATE, LOOP_TUBE_SHIFT, LOOP_SOLVE_SHIFT = 1, 2, 3, 6
#: The offset monitor checked the period that ended; its verdict; the attitude step's lag model took the
#: allocation's saturating branch.
LOOP_OFFSET_CHECKED, LOOP_OFFSET, LOOP_LAG_SATURATED = 512, 1024, 2048
#: The arm's step ran the cascade's settle step on the attitude's torque (``ArmPrepare.settle_attitude``);
#: a loop's step wrote its final plan's accelerations (``AttitudePrepare.plan_domega``,
#: ``ArmPrepare.plan_ddq``).
LOOP_SETTLED, LOOP_PLAN_RATES = 4096, 8192


class OffsetMonitorFields(ctypes.Structure):
    """``offset_monitor`` of ``loops.c``: a loop's offset monitor, run inside its compiled step (the same
    arithmetic as :class:`~aeromanip.controllers.monitors.OffsetMonitor`, which counts its verdicts)."""

    _fields_ = [(k, ctypes.c_int) for k in ("k", "active", "has_velocity", "has_assumed")]
    _fields_ += [(k, ctypes.c_double) for k in ("dt", "bound")]
    _fields_ += [(k, ctypes.c_void_p) for k in ("velocity", "assumed")]

    def setup(self, monitor: object, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Activate it for ``monitor`` over ``k`` entries.

        Parameters
        ----------
        monitor : OffsetMonitor or None
            The loop's monitor (its ``dt`` and ``bound``); None: inactive.
        k : int
            Entries of the velocity.

        Returns
        -------
        velocity, assumed : numpy.ndarray
            (k,) its buffers (the caller keeps them alive as long as the workspace is used).
        """
        velocity, assumed = np.zeros(k), np.zeros(k)
        self.k, self.active = k, int(monitor is not None)
        if monitor is not None:
            self.dt, self.bound = float(monitor.dt), float(monitor.bound)
        self.velocity, self.assumed = velocity.ctypes.data, assumed.ctypes.data
        self.forget()
        return velocity, assumed

    def forget(self) -> None:
        """Forget the last velocity and the assumed acceleration (the next call checks nothing)."""
        self.has_velocity = self.has_assumed = 0


class _Workspace(ctypes.Structure):
    """``tube_ws`` of ``tube_step.c``: sizes, flags and the addresses of the buffers one step reads and
    writes (the field order is the C struct's)."""

    _fields_ = (
        [(k, _I) for k in ("N", "n", "m", "np_", "tube", "n_term", "n_bounds", "has_prev")]
        + [
            (k, _P)
            for k in (
                "K absK Q P R x_max x_lim z_lo z_hi w_gain w_offset W_env idx Ff absFf ff ff_tol ff_floor "
                "ff_floor_tol box_own box_tight"
            ).split()
        ]
        + [("term_tol", ctypes.c_double)]
        + [
            (k, _P)
            for k in (
                "x x_ref A B u_lo u_hi prev_x prev_hull prev_u W z Phi Gam AK G u_margin hull freev QG E "
                "H f qpA bu bl term_e X out stage_s"
            ).split()
        ]
    )


class FusedStep:
    """The step of a :class:`TubeKernel` as one compiled call (``tube_step.c``, ``loops.c``).

    :meth:`step` runs what :meth:`TubeKernel.disturbance`, :meth:`~TubeKernel.predict`,
    :meth:`~TubeKernel.qp_data` and :meth:`~TubeKernel.bounds` do, writes the QP's numbers into the
    solver's buffers, solves through DAQP's C API, checks the terminal set without its rows and, where
    the plan meets it, does what :meth:`~TubeKernel.nominal` does and keeps the plan as the next step's
    previous one. :meth:`finish` is that last part alone, for a plan solved with the terminal rows.

    Parameters
    ----------
    kernel : TubeKernel
        A compiled kernel, set up with :meth:`~TubeKernel.set_disturbance` and
        :meth:`~TubeKernel.bind_bounds` (its buffers are the step's).
    H : numpy.ndarray
        (N m, N m) the solver's Hessian buffer.
    f : numpy.ndarray
        (N m,) its linear term.
    A : numpy.ndarray
        (r, N m) its constraint matrix; the first (N-1) n rows are the state rows.
    bu : numpy.ndarray
        Its whole upper bound vector (N m simple bounds first, then the r rows), written in place.
    bl : numpy.ndarray
        Its whole lower bound vector, like ``bu``.
    tube : bool
        Tighten by the tube (False: W = 0).
    W_env : numpy.ndarray
        (N, n) W(i) over the whole envelope, taken on the first step after a reset.
    Ff : numpy.ndarray
        (t, n) the terminal set's rows (t = 0: none).
    ff : numpy.ndarray
        (t,) their offsets.
    ff_floor : numpy.ndarray
        (t,) the least offset of a tightened terminal row.
    tol : float
        Slack of the terminal check.
    """

    def __init__(
        self,
        kernel: TubeKernel,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray,
        bu: np.ndarray,
        bl: np.ndarray,
        *,
        tube: bool,
        W_env: np.ndarray,
        Ff: np.ndarray,
        ff: np.ndarray,
        ff_floor: np.ndarray,
        tol: float,
    ):
        if not kernel.compiled:
            raise ValueError("kernel: the fused step needs the compiled kernel")
        k, N, n, m = kernel, kernel.N, kernel.n, kernel.m
        native.check_buffer("H", H, (N * m, N * m))
        native.check_buffer("f", f, (N * m,))
        native.check_buffer("bu", bu, bl.shape)
        if A.shape[1:] != (N * m,) or not A.flags.c_contiguous or A.shape[0] < (N - 1) * n:
            raise ValueError(f"A: expected a C-contiguous array of at least {(N - 1) * n} rows of {N * m}")
        t = Ff.shape[0]
        Ff = np.ascontiguousarray(Ff, dtype=float).reshape(t, n)
        ff_tol = np.ascontiguousarray(ff, dtype=float) + tol
        ff_floor_tol = np.ascontiguousarray(ff_floor, dtype=float) + tol
        ws = _Workspace(N=N, n=n, m=m, np_=k._xu_index.shape[0], tube=int(tube), n_term=t)
        ws.n_bounds, ws.has_prev, ws.term_tol = bu.shape[0], 0, float(tol)
        # Everything the C side reads stays referenced here for the workspace's lifetime.
        self._keep = arrays = {
            "K": k.K, "absK": k._absK, "Q": k.Q, "P": k.P, "R": k.R, "x_max": k._x_max, "x_lim": k._x_lim,
            "z_lo": k._lo, "z_hi": k._hi, "w_gain": k._w_gain, "w_offset": k._w_offset, "idx": k._xu_index,
            "x": k._x, "x_ref": k._x_ref, "A": k.A, "B": k.B, "u_lo": k._u_lo, "u_hi": k._u_hi,
            "prev_x": k.prev_x, "prev_hull": k.prev_hull, "prev_u": k.prev_u, "W": k.W, "z": k.xu,
            "Phi": k.Phi, "Gam": k.Gam, "AK": k.AK, "G": k.G, "u_margin": k.u_margin, "hull": k.hull,
            "freev": k.free, "QG": k._QG, "E": k._E, "X": k._X,
            "qpA": A, "H": H, "f": f, "bu": bu, "bl": bl,
            "W_env": np.ascontiguousarray(W_env, dtype=float), "Ff": Ff, "absFf": np.abs(Ff),
            "ff": np.ascontiguousarray(ff, dtype=float), "ff_tol": ff_tol,
            "ff_floor": np.ascontiguousarray(ff_floor, dtype=float), "ff_floor_tol": ff_floor_tol,
            "box_own": inner_box(Ff, ff_tol), "box_tight": inner_box(Ff, ff_floor_tol), "term_e": np.zeros(n),
        }  # fmt: skip
        bind(ws, arrays)
        self._ws = ws
        self._ref = self.address = ctypes.addressof(ws)
        self._kernel = k
        self._step_c, self._finish_c = k._lib.tube_step, k._lib.tube_finish
        #: [X; X − hull; X + hull; U] of the last :meth:`finish`, (3 (N+1) n + N m,).
        self.out = np.zeros(3 * (N + 1) * n + N * m)
        self._out_ptr = ws.out = _ptr(self.out)
        #: Views of :attr:`out`: (3, N+1, n) the plan and its tube's bounds, (N, m) the inputs.
        self.out_x = self.out[: 3 * (N + 1) * n].reshape(3, N + 1, n)
        self.out_u = self.out[3 * (N + 1) * n :].reshape(N, m)
        #: Wall time of the last compiled step's stages, s: the model's terms, the LPV model and the
        #: monitors, the tube and QP data (``tube_prepare``), DAQP's update and solve, the terminal check
        #: and the plan (``tube_finish``); the first two are 0 for a step whose model the caller wrote.
        self.stage_s = np.zeros(5)
        ws.stage_s = _ptr(self.stage_s)

    def reset(self) -> None:
        """Forget the previous plan (the next :meth:`prepare` takes ``W_env``)."""
        self._ws.has_prev = 0

    def step(
        self, x: np.ndarray, x_ref: np.ndarray, u_lo: np.ndarray, u_hi: np.ndarray, qp_address: int
    ) -> int:
        """The whole step in one compiled call (the model A, B: in the kernel's :attr:`~TubeKernel.A`,
        :attr:`~TubeKernel.B`): prepare, DAQP's solve, the terminal check and the plan (``tube_step``).

        Parameters
        ----------
        x : numpy.ndarray
            (n,) measured state.
        x_ref : numpy.ndarray
            (n,) reference.
        u_lo : numpy.ndarray
            (m,) lower corner of the actuator box.
        u_hi : numpy.ndarray
            (m,) upper corner of the actuator box.
        qp_address : int
            The :class:`~aeromanip.controllers.qp.CompiledDAQP` of the QP whose buffers the step writes.

        Returns
        -------
        int
            The prepare flags (:data:`PREPARE_CLAMPED`, :data:`PREPARE_EMPTY`, :data:`PREPARE_ASSUMED`)
            or-ed with the solve flags (:data:`SOLVE_OK`, :data:`SOLVE_TERMINAL_UNMET`,
            :data:`SOLVE_LEFT_ASSUMED`) shifted by :data:`LOOP_TUBE_SHIFT`; the plan is in :attr:`out`.
        """
        k = self._kernel
        k._x[:] = x
        k._x_ref[:] = x_ref
        k._u_lo[:] = u_lo
        k._u_hi[:] = u_hi
        return self._step_c(self._ref, qp_address)

    def finish(self, U_address: int, terminal: bool, tight: bool, check: bool) -> int:
        """Everything after the solve, for the solution at ``U_address``.

        Parameters
        ----------
        U_address : int
            Address of the (N m,) solution (a solver's output buffer).
        terminal : bool
            Check x̃(N) ∈ X_f ⊖ R(N) first; when it fails nothing else is done.
        tight : bool
            The step tightened by the tube (the terminal offsets are X_f ⊖ R(N)'s, else X_f's).
        check : bool
            Check whether the plan and its tube left the bounds W assumed.

        Returns
        -------
        int
            :data:`FINISH_TERMINAL_UNMET` (then call again with the solution that imposes the rows, or
            with ``terminal=False``), else :data:`FINISH_LEFT_ASSUMED` or 0; the plan is in :attr:`out`.
        """
        return self._finish_c(self._ref, U_address, int(terminal), int(tight), int(check), self._out_ptr)

    def keep(self, X: np.ndarray, U: np.ndarray) -> None:
        """Make (X, U) the previous plan (a fallback's), with this step's hull.

        Parameters
        ----------
        X : numpy.ndarray
            (N+1, n) the plan.
        U : numpy.ndarray
            (N, m) its inputs.
        """
        k = self._kernel
        np.copyto(k.prev_x, X)
        np.copyto(k.prev_u, U)
        np.copyto(k.prev_hull, k.hull)
        self._ws.has_prev = 1


#: Outcomes of the compiled cutting planes (``tube_cut.c``).
CUT_MET, CUT_INFEASIBLE, CUT_FULL = 1, 2, 3


class _CutWorkspace(ctypes.Structure):
    """``tube_cut_ws`` of ``tube_cut.c`` (the field order is the C struct's)."""

    _fields_ = [(k, _I) for k in ("per_round", "capacity", "rounds", "iterations")]
    _fields_ += [("solve_time", ctypes.c_double)]
    _fields_ += [(k, _P) for k in ("solver", "H", "f", "A", "bu", "bl", "x", "g", "left", "taken")]


class TerminalCut:
    """The cutting planes of :meth:`~aeromanip.controllers.tube.TubeLPVMPC.impose_terminal` as one
    compiled call (``tube_cut.c``), after a :class:`FusedStep` step whose plan left X_f ⊖ R(N).

    Parameters
    ----------
    fused : FusedStep
        The step (its workspace holds the terminal rows, the prediction, the tube and the QP's numbers).
    qp : DenseQP
        The cut problem, whose buffers the call writes: the step's state rows, ``capacity`` terminal rows,
        then its input rows.
    solver : CompiledDAQP
        DAQP's C API over ``qp``'s buffers.
    per_round : int
        Rows added per round.
    capacity : int
        Terminal rows ``qp`` holds.
    """

    def __init__(self, fused: FusedStep, qp: DenseQP, solver: CompiledDAQP, *, per_round: int, capacity: int):
        ws = fused._ws
        t, N, m = ws.n_term, ws.N, ws.m
        if not 0 < per_round <= capacity <= t:
            raise ValueError(f"per_round, capacity: expected 0 < {per_round} <= {capacity} <= {t} rows")
        bu, bl = qp.bounds
        native.check_buffer("H", qp.H, (N * m, N * m))
        native.check_buffer("A", qp.A, (ws.n_bounds - N * m + capacity, N * m))
        native.check_buffer("bu", bu, (ws.n_bounds + capacity,))
        self._keep = arrays = {
            "H": qp.H, "f": qp.f, "A": qp.A, "bu": bu, "bl": bl, "x": qp.solution,
            "g": np.zeros(t), "left": np.zeros(per_round), "taken": np.zeros(per_round, dtype=np.intc),
        }  # fmt: skip
        c = _CutWorkspace(per_round=per_round, capacity=capacity, solver=solver.address)
        bind(c, arrays)
        self._ws, self._solver = c, solver
        self._step_ref, self._ref = fused.address, ctypes.addressof(c)
        self._cut_c = fused._kernel._lib.tube_cut

    def __call__(self, U_address: int, tight: bool) -> int:
        """Impose the terminal rows on this step's QP.

        Parameters
        ----------
        U_address : int
            Address of the (N m,) plan without them.
        tight : bool
            The step tightened by the tube (the offsets are X_f ⊖ R(N)'s, else X_f's).

        Returns
        -------
        int
            :data:`CUT_MET` (the plan is ``U`` when :attr:`rounds` is 0, else the cut problem's solution),
            :data:`CUT_INFEASIBLE` or :data:`CUT_FULL`.
        """
        return self._cut_c(self._step_ref, self._ref, U_address, int(tight))

    @property
    def rounds(self) -> int:
        """Solves of the last call."""
        return self._ws.rounds

    @property
    def iterations(self) -> int:
        """DAQP's iterations over the last call's solves."""
        return self._ws.iterations

    @property
    def solve_time(self) -> float:
        """DAQP's solve times over the last call's solves, s."""
        return self._ws.solve_time


class TubeKernel:
    """Buffers and arithmetic of one tube LPV-MPC's step (see the module docstring).

    Parameters
    ----------
    N : int
        Horizon.
    n : int
        Number of states.
    m : int
        Number of inputs.
    K : numpy.ndarray
        (m, n) ancillary gain.
    Q : numpy.ndarray
        (n, n) stage weight of the state.
    P : numpy.ndarray
        (n, n) terminal weight.
    R : numpy.ndarray
        (m, m) input weight.
    compiled : bool, optional
        Use the C implementation (default: when :func:`aeromanip.native.native_enabled`); the NumPy one
        (and a warning) when it does not compile.

    Attributes
    ----------
    A : numpy.ndarray
        (N, n, n) input of :meth:`predict` (pass this array to skip a copy).
    B : numpy.ndarray
        (N, n, m) input of :meth:`predict` (pass this array to skip a copy).
    W : numpy.ndarray
        (N, n) input of :meth:`predict` (pass this array to skip a copy); :meth:`disturbance` writes it.
    Phi : numpy.ndarray
        (N n, n) Φ of the prediction x̃(1..N) = Φ x + Γ U.
    Gam : numpy.ndarray
        (N n, N m) Γ of the prediction.
    G : numpy.ndarray
        (N+1, n, N n) generators of the tube R(0..N).
    u_margin : numpy.ndarray
        (N, m) support of K R(i) along each input axis, i = 0..N-1.
    hull : numpy.ndarray
        (N+1, n) half-widths of the interval hull of R(i), i = 0..N.
    free : numpy.ndarray
        (N n,) the free response Φ x.
    xu : numpy.ndarray
        (N, n+m) the |x|, |u| bounds of the last :meth:`disturbance`.

    Notes
    -----
    The attributes are written by the step methods: read them, do not keep them.

    Set up once with :meth:`bind_qp`, :meth:`set_disturbance` and :meth:`bind_bounds`; then each step
    calls :meth:`disturbance` (when there is a previous plan), :meth:`predict`, :meth:`qp_data`,
    :meth:`bounds` and, after the QP, :meth:`nominal`, in this order (each reads what the previous wrote).
    """

    def __init__(
        self,
        N: int,
        n: int,
        m: int,
        K: np.ndarray,
        Q: np.ndarray,
        P: np.ndarray,
        R: np.ndarray,
        *,
        compiled: bool | None = None,
    ):
        self.N, self.n, self.m = N, n, m
        self.K = np.ascontiguousarray(K, dtype=float)
        self.Q, self.P, self.R = (np.ascontiguousarray(a, dtype=float) for a in (Q, P, R))
        self.A, self.B, self.W = np.zeros((N, n, n)), np.zeros((N, n, m)), np.zeros((N, n))
        self.Phi, self.Gam = np.zeros((N * n, n)), np.zeros((N * n, N * m))
        self.G, self.AK = np.zeros((N + 1, n, N * n)), np.zeros((N, n, n))
        self.u_margin, self.hull = np.zeros((N, m)), np.zeros((N + 1, n))
        self.free = np.zeros(N * n)
        self._x, self._x_ref = np.zeros(n), np.zeros(n)
        self._QG, self._E = np.zeros((N * n, N * m)), np.zeros(N * n)
        lib = _kernels() if native.wanted(compiled) else None
        self.compiled = lib is not None
        if self.compiled:
            self._lib = lib  # keeps the library loaded
            arrays = (self.A, self.B, self.K, self.W, self.Phi, self.Gam, self.AK, self.G)
            self._predict_args = (N, n, m) + tuple(map(_ptr, (*arrays, self.u_margin, self.hull)))
            self._predict_c = lib.tube_predict
            self._qp_c = lib.tube_qp
            self._disturbance_c = lib.tube_disturbance
            self._qp_head = (N, n, m) + tuple(map(_ptr, (self.Phi, self.Gam, self.Q, self.P, self.R)))
            self._qp_mid = tuple(map(_ptr, (self._x, self._x_ref, self.free, self._QG, self._E)))
        else:
            self._init_numpy()

    @property
    def x(self) -> np.ndarray:
        """(n,) the measured state of the current step (written by :meth:`qp_data` or the fused step)."""
        return self._x

    @property
    def x_ref(self) -> np.ndarray:
        """(n,) the reference of the current step."""
        return self._x_ref

    @property
    def u_lo(self) -> np.ndarray:
        """(m,) lower corner of the current step's actuator box (after :meth:`bind_bounds`)."""
        return self._u_lo

    @property
    def u_hi(self) -> np.ndarray:
        """(m,) upper corner of the current step's actuator box (after :meth:`bind_bounds`)."""
        return self._u_hi

    # ------------------------------------------------------------------------------------------
    def set_disturbance(
        self,
        w_gain: np.ndarray,
        xu_index: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        w_offset: np.ndarray,
    ) -> None:
        """The map of :meth:`disturbance`: W(i) = (i+1) (z[xu_index] @ w_gain) + w_offset, z clipped to
        [lo, hi].

        Parameters
        ----------
        w_gain : numpy.ndarray
            (p, n) gain from the selected bounds to W.
        xu_index : numpy.ndarray
            (p,) indices into z = (|x|, |u|) bounds (n + m).
        lo : numpy.ndarray
            (n + m,) lower clip of z.
        hi : numpy.ndarray
            (n + m,) upper clip of z.
        w_offset : numpy.ndarray
            (n,) constant share of every W(i).
        """
        N, n, m = self.N, self.n, self.m
        self._w_gain = np.ascontiguousarray(w_gain, dtype=float)
        self._xu_index = np.ascontiguousarray(xu_index, dtype=np.int64)
        self._lo, self._hi = (np.ascontiguousarray(a, dtype=float) for a in (lo, hi))
        self._w_offset = np.ascontiguousarray(w_offset, dtype=float)
        self._absK = np.abs(self.K)
        self._absKT = self._absK.T  # a transposed view, as the products of the reference use it
        self._steps = np.arange(1, N + 1)[:, None]
        self.xu = np.zeros((N, n + m))
        self.prev_x, self.prev_hull, self.prev_u = (
            np.zeros((N + 1, n)),
            np.zeros((N + 1, n)),
            np.zeros((N, m)),
        )
        self._hull_u = np.zeros((N, m))
        if self.compiled:
            arrays = (self.prev_x, self.prev_hull, self.prev_u, self._absK, self._lo, self._hi)
            arrays += (self._xu_index, self._w_gain, self._w_offset, self.xu, self.W)
            self._dist_args = (N, n, m, self._xu_index.shape[0]) + tuple(map(_ptr, arrays))
            self._absK_ptr, self._xu_ptr = _ptr(self._absK), _ptr(self.xu)

    def disturbance(self, prev_x: np.ndarray, prev_hull: np.ndarray, prev_u: np.ndarray) -> None:
        """W (into :attr:`W`) and the |x|, |u| bounds it assumed (into :attr:`xu`) from the previous plan.

        See :meth:`set_disturbance`. Arrays that are already :attr:`prev_x`, :attr:`prev_hull` or
        :attr:`prev_u` are not copied.

        Parameters
        ----------
        prev_x : numpy.ndarray
            (N+1, n) the previous plan x̃(0..N|k-1).
        prev_hull : numpy.ndarray
            (N+1, n) its hull.
        prev_u : numpy.ndarray
            (N, m) ũ(0..N-1|k-1).
        """
        for buf, a in ((self.prev_x, prev_x), (self.prev_hull, prev_hull), (self.prev_u, prev_u)):
            if a is not buf:
                np.copyto(buf, a)
        if self.compiled:
            self._disturbance_c(*self._dist_args)
        else:
            self._disturbance_numpy()

    def bind_bounds(
        self,
        x_max: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        bl: np.ndarray,
        bu: np.ndarray,
    ) -> None:
        """The state box half-widths and where :meth:`bounds` writes (the solver's own buffers).

        Parameters
        ----------
        x_max : numpy.ndarray
            (n,) state box half-widths.
        lb : numpy.ndarray
            (N m,) lower input bounds, written by :meth:`bounds`.
        ub : numpy.ndarray
            (N m,) upper input bounds, written by :meth:`bounds`.
        bl : numpy.ndarray
            ((N-1) n,) lower bounds of the state rows, written by :meth:`bounds`.
        bu : numpy.ndarray
            ((N-1) n,) upper bounds of the state rows, written by :meth:`bounds`.

        Raises
        ------
        ValueError
            Where a buffer is not a writable C-contiguous float64 array of its size.
        """
        N, n, m = self.N, self.n, self.m
        for name, a, size in (
            ("lb", lb, N * m),
            ("ub", ub, N * m),
            ("bl", bl, (N - 1) * n),
            ("bu", bu, (N - 1) * n),
        ):
            native.check_buffer(name, a, (size,))
        self._x_max = np.ascontiguousarray(x_max, dtype=float)
        self._x_lim = 0.9 * self._x_max
        self._u_lo, self._u_hi = np.zeros(m), np.zeros(m)
        self._lb, self._ub, self._bl, self._bu = lb, ub, bl, bu
        self._X, self._U = np.zeros((N + 1, n)), np.zeros(N * m)
        if self.compiled:
            self._bounds_in = tuple(map(_ptr, (self._u_lo, self._u_hi, self._x_max, self._x_lim)))
            self._bounds_out = tuple(map(_ptr, (self.u_margin, self.hull, self.free, lb, ub, bl, bu)))
            self._nominal_args = tuple(map(_ptr, (self._x, self.free, self.Gam, self._U, self.hull)))
            self._bounds_c, self._nominal_c = self._lib.tube_bounds, self._lib.tube_nominal
            self._X_ptr = _ptr(self._X)

    def bounds(self, u_lo: np.ndarray, u_hi: np.ndarray, tube: bool) -> tuple[bool, bool]:
        """Input and state-row bounds of the tightened QP (after :meth:`predict` and :meth:`qp_data`).

        Parameters
        ----------
        u_lo : numpy.ndarray
            (m,) lower corner of the actuator box.
        u_hi : numpy.ndarray
            (m,) upper corner of the actuator box.
        tube : bool
            Tighten by the tube; False gives the nominal bounds.

        Returns
        -------
        clamped : bool
            The tube was wider than a limit (|K R(i)| > 45 % of the input range, or the hull of R(i),
            i >= 1, > 90 % of x_max), so the bounds are the untightened ones.
        empty : bool
            Some lower bound exceeds its upper bound.
        """
        self._u_lo[:] = u_lo
        self._u_hi[:] = u_hi
        if self.compiled:
            N, n, m = self.N, self.n, self.m
            flags = self._bounds_c(N, n, m, int(tube), *self._bounds_in, *self._bounds_out)
            return bool(flags & 1), bool(flags & 2)
        return self._bounds_numpy(tube)

    def nominal(self, U: np.ndarray, check: bool) -> tuple[np.ndarray, bool]:
        """The nominal plan [x; Φ x + Γ U] of the solution U.

        Parameters
        ----------
        U : numpy.ndarray
            (N m,) the QP's solution ũ(0..N-1).
        check : bool
            Check whether the plan and its tube leave the bounds :attr:`xu` that W assumed.

        Returns
        -------
        plan : numpy.ndarray
            (N+1, n) the nominal plan, a new array.
        left : bool
            With ``check``, whether the plan and its tube leave the bounds :attr:`xu`.
        """
        np.copyto(self._U, U)
        if self.compiled:
            N, n, m = self.N, self.n, self.m
            out = self._nominal_c(
                N, n, m, int(check), *self._nominal_args, self._absK_ptr, self._xu_ptr, self._X_ptr
            )
            return self._X.copy(), bool(out)
        return self._nominal_numpy(check)

    def predict(self, A: np.ndarray, B: np.ndarray, W: np.ndarray) -> None:
        """Φ, Γ, the tube generators G, ``hull`` and ``u_margin`` for the model A, B and the boxes W.

        Parameters
        ----------
        A : numpy.ndarray
            (N, n, n) nominal state matrices along the horizon.
        B : numpy.ndarray
            (N, n, m) nominal input matrices along the horizon.
        W : numpy.ndarray
            (N, n) half-widths of the boxes W(i).
        """
        if A is not self.A:
            np.copyto(self.A, A)
        if B is not self.B:
            np.copyto(self.B, B)
        if W is not self.W:
            np.copyto(self.W, W)
        if self.compiled:
            self._predict_c(*self._predict_args)
        else:
            self._predict_numpy()

    def bind_qp(self, H: np.ndarray, f: np.ndarray) -> None:
        """Where :meth:`qp_data` writes H and f: the solver's own buffers, bound once.

        Parameters
        ----------
        H : numpy.ndarray
            (N m, N m) Hessian buffer.
        f : numpy.ndarray
            (N m,) linear-term buffer.

        Raises
        ------
        ValueError
            Where a buffer is not a writable C-contiguous float64 array of its shape.
        """
        Nm = self.N * self.m
        native.check_buffer("H", H, (Nm, Nm))
        native.check_buffer("f", f, (Nm,))
        self._H, self._f = H, f
        self._qp_out = (_ptr(H), _ptr(f))

    def qp_data(self, x: np.ndarray, x_ref: np.ndarray) -> None:
        """``free`` = Φ x, and H, f of the condensed QP written into the arrays of :meth:`bind_qp`.

        Parameters
        ----------
        x : numpy.ndarray
            (n,) measured state.
        x_ref : numpy.ndarray
            (n,) reference, held over the horizon.
        """
        self._x[:] = x
        self._x_ref[:] = x_ref
        if self.compiled:
            self._qp_c(*self._qp_head, *self._qp_mid, *self._qp_out)
        else:
            self._qp_numpy(self._H, self._f)

    # ------------------------------------------------------------------------------------------
    # The NumPy reference implementation
    # ------------------------------------------------------------------------------------------
    def _init_numpy(self) -> None:
        N, n, m = self.N, self.n, self.m
        self._rows = [slice(i * n, (i + 1) * n) for i in range(N)]
        self._cols = [slice(i * m, (i + 1) * m) for i in range(N)]
        self._eye = np.eye(n)
        Nn = N * n
        # The diagonal of block i of R(i+1) in G (where W(i) goes): G[i+1, r, i n + r], a strided view.
        self._G_diag = np.lib.stride_tricks.as_strided(
            self.G[1:], shape=(N, n), strides=((n * Nn + n) * 8, (Nn + 1) * 8), writeable=True
        )
        self._KG, self._absG = np.zeros((N, m, Nn)), np.zeros_like(self.G)
        self._Qbar = np.kron(np.eye(N), self.Q)
        self._Qbar[-n:, -n:] = self.P
        self._Rbar = np.kron(np.eye(N), self.R)
        self._GQ, self._xr = np.zeros((N * m, Nn)), np.zeros(Nn)

    def _predict_numpy(self) -> None:
        N, n = self.N, self.n
        A, B, Phi, Gam, rows, cols = self.A, self.B, self.Phi, self.Gam, self._rows, self._cols
        m = self.m
        # Γ's blocks above the diagonal stay zero (set at construction, never written).
        np.matmul(A[0], self._eye, out=Phi[rows[0]])
        Gam[rows[0], cols[0]] = B[0]
        for i in range(1, N):
            r, rp = rows[i], rows[i - 1]
            np.matmul(A[i], Gam[rp, : i * m], out=Gam[r, : i * m])
            Gam[r, cols[i]] = B[i]
            np.matmul(A[i], Phi[rp], out=Phi[r])
        AK = np.matmul(B, self.K, out=self.AK)
        np.add(A, AK, out=AK)
        G = self.G
        # Only the W(i) diagonals and the propagated blocks G[i+1, :, :i n] are ever written: the rest of G
        # keeps the zeros it was created with.
        self._G_diag[:] = self.W
        for i in range(1, N):
            a = i * n
            np.matmul(AK[i], G[i, :, :a], out=G[i + 1, :, :a])
        KG = np.matmul(self.K, G[:N], out=self._KG)
        np.abs(KG, out=KG).sum(axis=-1, out=self.u_margin)
        np.abs(G, out=self._absG).sum(axis=-1, out=self.hull)

    def _disturbance_numpy(self) -> None:
        N, n = self.N, self.n
        hull = self.prev_hull[1:]
        xu = self.xu
        xb, ub = xu[:, :n], xu[:, n:]
        np.abs(self.prev_x[1:], out=xb)
        xb += hull
        prev_u = self.prev_u
        np.abs(prev_u[1:], out=ub[: N - 1])
        np.abs(prev_u[N - 1], out=ub[N - 1])
        ub += np.matmul(hull, self._absKT, out=self._hull_u)
        np.minimum(np.maximum(xu, self._lo, out=xu), self._hi, out=xu)  # np.clip's values
        np.multiply(self._steps, xu[:, self._xu_index] @ self._w_gain, out=self.W)
        self.W += self._w_offset

    def _bounds_numpy(self, tube: bool) -> tuple[bool, bool]:
        N, n = self.N, self.n
        u_margin, x_margin = self.u_margin, self.hull[1:]
        u_lo, u_hi = self._u_lo, self._u_hi
        clamped = tube and bool((u_margin > 0.45 * (u_hi - u_lo)).any() or (x_margin > self._x_lim).any())
        if not tube or clamped:
            u_margin, x_margin = np.zeros_like(u_margin), np.zeros_like(x_margin)
        self._lb.reshape(N, -1)[:] = u_lo + u_margin
        self._ub.reshape(N, -1)[:] = u_hi - u_margin
        xm = (self._x_max - x_margin[:-1]).reshape(-1)
        free = self.free[: (N - 1) * n]
        np.subtract(xm, free, out=self._bu)
        np.subtract(-xm, free, out=self._bl)
        empty = bool((self._lb > self._ub).any() or (self._bl > self._bu).any())
        return clamped, empty

    def _nominal_numpy(self, check: bool) -> tuple[np.ndarray, bool]:
        N, n, m = self.N, self.n, self.m
        X = np.empty((N + 1, n))
        X[0] = self._x
        X.reshape(-1)[n:] = self.free + self.Gam @ self._U
        if not check:
            return X, False
        hull = self.hull[:N]
        used_x = np.abs(X[:N]) + hull
        used_u = np.abs(self._U.reshape(N, m)) + hull @ self._absKT
        return X, bool((np.hstack([used_x, used_u]) > self.xu + 1e-9).any())

    def _qp_numpy(self, H: np.ndarray, f: np.ndarray) -> None:
        Gam, N, n = self.Gam, self.N, self.n
        free = np.matmul(self.Phi, self._x, out=self.free)
        GQ = np.matmul(Gam.T, self._Qbar, out=self._GQ)
        np.matmul(GQ, Gam, out=H)
        H += self._Rbar
        H *= 2.0
        xr = self._xr
        xr.reshape(N, n)[:] = self._x_ref
        np.subtract(free, xr, out=xr)
        np.matmul(GQ, xr, out=f)
        f *= 2.0
