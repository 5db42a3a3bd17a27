"""The online tube-based LPV-MPC (paper eqs. (31)-(38) / (43)-(48)), one implementation for the attitude and
the arm. It takes a finished :class:`~aeromanip.controllers.tube.design.TubeDesign`; every step:

1. the nominal model along θ̃(i|k) (supplied by the caller, eqs. 26-31);
2. W(i|k) in closed form (eq. 34): ``|w| <= (i+1)·w̄₁`` componentwise, w̄₁ the box of one step's
   parameter drift over the operating envelope — the parameter measured at the start of a step drifts
   during it, so the first predicted state is already uncertain (the paper's Σ_{p=1}^{i} would make
   R(1) = {0});
3. reachable sets (35) as zonotopes, tightening (36) by support functions;
4. the condensed QP (37)/(47) with ũ(0|k) constrained too and x̃(N) ∈ X_f ⊖ R(N), solved by DAQP;
5. u = K e + ũ (eq. 32). As in the paper the nominal starts at the measurement (R(0) = {0}), so e(0) = 0
   and the applied input is ũ(0|k); K shapes the tube and acts in the fallback.

A failed QP never stops the loop: the shifted previous nominal input plus ancillary feedback on the
error to the previous prediction is used, then the LQR law; both are clipped to the input box and
counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.contracts import LoopInfo
from aeromanip.controllers.qp import CompiledDAQP, DenseQP, QPResult, QPStatus, compiled_daqp_supported
from aeromanip.controllers.tube.design import TubeDesign
from aeromanip.controllers.tube.kernel import (
    CUT_FULL,
    FINISH_LEFT_ASSUMED,
    LOOP_TUBE_SHIFT,
    PREPARE_ASSUMED,
    PREPARE_CLAMPED,
    PREPARE_EMPTY,
    SOLVE_LEFT_ASSUMED,
    SOLVE_OK,
    SOLVE_TERMINAL_UNMET,
    FusedStep,
    TerminalCut,
    TubeKernel,
)
from aeromanip.sets import tighten_box
from aeromanip.types import filled

__all__ = ["TubeStep", "TubeLPVMPC", "TERMINAL_CHECK_TOL", "loop_code_path", "loop_info"]


#: How far (a distance: the rows of X_f are unit-norm) a plan solved without some of the terminal rows may
#: end beyond X_f ⊖ R(N) and still be taken as the solution with them (DAQP's primal tolerance is 1e-10 here).
TERMINAL_CHECK_TOL = 1e-9

#: Rounds of cutting planes (:meth:`TubeLPVMPC.impose_terminal`, n rows each) before the whole terminal
#: set is imposed at once.
TERMINAL_CUT_ROUNDS = 4


@dataclass(frozen=True)
class TubeStep:
    """What one tube LPV-MPC step produced.

    Parameters
    ----------
    u : numpy.ndarray
        (m,) input to apply.
    status : str
        "ok"; "tube_clamped" (tube wider than the constraints: solved without tightening);
        "no_terminal" (solved without the terminal constraint); "fallback_shifted" or "fallback_lqr" (the
        QP failed).
    nominal_x : numpy.ndarray
        (N+1, n) x̃(0..N|k).
    nominal_u : numpy.ndarray
        (N, m) ũ(0..N-1|k).
    tube_lo : numpy.ndarray
        (N+1, n) lower corner of the interval hull of x̃(i|k) ⊕ R(i|k).
    tube_hi : numpy.ndarray
        (N+1, n) upper corner of that interval hull.
    qp_time_s : float
        DAQP's solves, s (with the terminal rows imposed, all of the step's).
    tighten_time_s : float
        W, prediction, tube, QP data and bounds, s.
    tightened_empty : bool
        The (clamped) tightened bounds crossed.
    clamped : bool
        The tube was wider than 90 % of a constraint box; the step solved the nominal problem.
    """

    u: np.ndarray
    status: str
    nominal_x: np.ndarray
    nominal_u: np.ndarray
    tube_lo: np.ndarray
    tube_hi: np.ndarray
    qp_time_s: float
    tighten_time_s: float
    tightened_empty: bool
    clamped: bool


class TubeLPVMPC:
    """The online tube LPV-MPC of eqs. (31)-(38) / (43)-(48) for one system.

    Parameters
    ----------
    design : TubeDesign
        The offline design.
    N : int
        Horizon.
    Q : numpy.ndarray
        (n, n) stage weight of the state.
    R : numpy.ndarray
        (m, m) stage weight of the input.
    x_max : numpy.ndarray
        (n,) state box half-widths.
    tube : bool, default True
        False gives the nominal LPV-MPC (no tightening, no terminal set shrinkage by R(N): the
        ``lpv-mpc-notube`` ablation and the ERTF baseline).
    terminal : bool, default True
        Impose x̃(N) ∈ X_f ⊖ R(N).
    input_rows : numpy.ndarray, optional
        (r, m) rows E of further constraints ``lo <= E ũ(0|k) <= hi`` on the first input, with ``lo``,
        ``hi`` given each step (the attitude's: the allocation's rotor thrust limits). ũ(0|k) is the
        applied input (x̃(0|k) = x(k), e = 0), so these rows need no tightening.

    Notes
    -----
    Cost (38) with the tracking error at the terminal state too: Σ_{i<N} ||x̃(i) − r||²_Q + ||ũ(i)||²_R
    + ||x̃(N) − r||²_P (the printed terminal cost x̃(N)ᵀ P x̃(N) would pull every reference to zero).
    The QP is condensed (decision variables ũ(0..N-1)); its Hessian and constraint matrix change with
    θ̃(i|k) every step and are written into preallocated arrays and handed to DAQP's update.
    """

    def __init__(
        self,
        design: TubeDesign,
        N: int,
        Q: np.ndarray,
        R: np.ndarray,
        x_max: np.ndarray,
        *,
        tube: bool = True,
        terminal: bool = True,
        input_rows: np.ndarray | None = None,
    ):
        self.design, self.N, self.tube, self.terminal = design, int(N), tube, terminal
        n, m = design.B0.shape
        self.n, self.m = n, m
        self.x_max = np.asarray(x_max, float)
        self.K = design.K
        Ff, ff = design.X_f.F, design.X_f.f
        self._Ff, self._ff = Ff, ff
        N = self.N
        # State rows x̃(1..N-1) (box) and the rows on ũ(0); inputs are DAQP simple bounds. The terminal
        # rows are checked before they are imposed: ``qp`` has none, and only when its plan ends outside
        # X_f ⊖ R(N) are they imposed, by cutting planes on ``qp_cut`` (room for a few of them between the
        # same rows: :meth:`impose_terminal`). The terminal set is seldom active and has hundreds of rows
        # (364 and 1174 in the paper's designs), which DAQP would otherwise transform every step (the
        # Hessian changes with θ̃). ``qp_terminal`` holds them all: the checks' reference problem, and
        # the last resort of the cutting planes.
        self._n_state_rows = nsr = (N - 1) * n
        self._n_term = Ff.shape[0] if terminal else 0
        E = np.zeros((0, m)) if input_rows is None else np.atleast_2d(np.asarray(input_rows, float))
        self._n_input_rows = E.shape[0]
        self._term = slice(nsr, nsr + self._n_term)  # the terminal rows of qp_terminal
        self._cut_per_round = min(n, self._n_term)
        self._cut = slice(nsr, nsr + min(TERMINAL_CUT_ROUNDS * n, self._n_term))  # those of qp_cut
        self.kernel = TubeKernel(N, n, m, self.K, Q, design.P, R)

        def make_qp(rows: int) -> DenseQP:
            A = np.zeros((nsr + rows + E.shape[0], N * m))
            A[A.shape[0] - E.shape[0] :, :m] = E  # constant: the rows rewritten each step are above them
            return DenseQP(
                2 * np.kron(np.eye(N), R),  # H at Γ = 0; every step writes its own
                np.zeros(N * m),
                A,
                np.zeros(A.shape[0]),
                np.zeros(A.shape[0]),
                lb=np.zeros(N * m),
                ub=np.zeros(N * m),
                settings={"primal_tol": 1e-10},
            )

        self.qp = make_qp(0)
        self.qp_terminal = make_qp(self._n_term) if self._n_term else None
        self.qp_cut = make_qp(self._cut.stop - nsr) if self._n_term else None
        self._abs_Ff = np.abs(Ff)
        # Work buffers of the terminal check (no allocation per step): F_f (x̃(N) − r), the offsets' lower
        # bound, and whether a row is within it; the right-hand sides of the terminal rows.
        self._terminal_e = np.zeros(n)
        self._terminal_lhs = np.zeros(self._n_term)
        self._terminal_rhs = np.zeros(self._n_term)
        self._terminal_lower = np.zeros(self._n_term)
        self._terminal_ok = np.zeros(self._n_term, dtype=bool)
        self._terminal_tight = False
        self._solved_without_terminal = False
        self.kernel.bind_qp(self.qp.H, self.qp.f)
        self._terminal_ref = self.kernel.x_ref  # this step's reference, for the terminal rows
        steps = np.arange(1, N + 1)[:, None]  # W(i) = (i+1)·w̄(i), i = 0..N-1, affects x̃(i+1)
        self._W_env = steps * design.w1 + design.w_offset
        self._w_zero = np.zeros_like(self._W_env)
        em = design.entry_map
        # w̄ = Σ_j Δθ̄_j |s_j| |z_j| scattered to row r_j, z = (x, u)[xu_index]: one matmul per step,
        # z within [5 %, 100 %] of the envelope.
        w_gain = np.zeros((em.n_params, n))
        w_gain[np.arange(em.n_params), em.row] = design.rate_bound * np.abs(em.scale)
        ceiling = np.concatenate([design.x_env, design.u_env])
        self.kernel.set_disturbance(w_gain, em.xu_index, 0.05 * ceiling, ceiling, design.w_offset)
        # The DAQP buffers are written in place: the constraint matrix and the bounds are the QP's own.
        qp = self.qp
        self.kernel.bind_bounds(self.x_max, qp.lb, qp.ub, qp.blower[:nsr], qp.bupper[:nsr])
        self._ff_floor = 0.1 * ff
        self._ff_tol, self._ff_floor_tol = ff + TERMINAL_CHECK_TOL, self._ff_floor + TERMINAL_CHECK_TOL
        # With the compiled kernel a step is one native call, the solve included (FusedStep); the
        # stage-by-stage path below is the reference (and what runs without a compiler).
        self._fused: FusedStep | None = None
        self._terminal_cut: TerminalCut | None = None
        self._compiled_cut = self._compiled_terminal = None
        if self.kernel.compiled and compiled_daqp_supported():
            rows = slice(0, self._n_term)
            bu, bl = qp.bounds
            self._fused = FusedStep(
                self.kernel,
                qp.H,
                qp.f,
                qp.A,
                bu,
                bl,
                tube=tube,
                W_env=self._W_env,
                Ff=Ff[rows],
                ff=ff[rows],
                ff_floor=self._ff_floor[rows],
                tol=TERMINAL_CHECK_TOL,
            )
            # The QP solved within the compiled call: DAQP's C API on a workspace of its own.
            self._compiled_qp = CompiledDAQP(qp, self.kernel._lib)
            self.qp_address = self._compiled_qp.address
            self._solution = qp.x_address
            # The rare solves with the terminal rows imposed go through the C API as well.
            if self._n_term:
                cut = self.qp_cut
                self._compiled_cut = CompiledDAQP(cut, self.kernel._lib)
                self._compiled_terminal = CompiledDAQP(self.qp_terminal, self.kernel._lib)
                self._terminal_cut = TerminalCut(
                    self._fused,
                    cut,
                    self._compiled_cut,
                    per_round=self._cut_per_round,
                    capacity=self._cut.stop - self._cut.start,
                )
        self.reset()

    @property
    def fused(self) -> bool:
        """Whether a step runs as the one compiled call of :class:`FusedStep` (else stage by stage)."""
        return self._fused is not None

    def reset(self) -> None:
        """Forget the previous solution and the counters."""
        self._prev_x: np.ndarray | None = None
        self._prev_u: np.ndarray | None = None
        self._shifted_in_a_row = 0
        self.w_assumption_exceeded = 0
        self.clamped_steps = 0
        self.terminal_solves = 0  # steps whose plan needed the terminal rows imposed
        self.terminal_rounds = 0  # cutting-plane rounds over those steps (QPs solved with some rows)
        self.terminal_full = 0  # of those steps, the ones that imposed the whole set (rounds ran out)
        self.fallbacks = {"tube_clamped": 0, "no_terminal": 0, "fallback_shifted": 0, "fallback_lqr": 0}
        # The solvers forget their working sets too: a reset MPC gives the numbers of a new one.
        for qp in (self.qp, self.qp_terminal, self.qp_cut):
            if qp is not None:
                qp.reset()
        if self._fused is not None:
            self._fused.reset()
            self._compiled_qp.reset()
            for solver in (self._compiled_cut, self._compiled_terminal):
                if solver is not None:
                    solver.reset()

    @property
    def previous_nominal(self) -> np.ndarray | None:
        """(N+1, n) the nominal state trajectory of the previous step (None before the first)."""
        return self._prev_x

    def __call__(
        self,
        x: np.ndarray,
        x_ref: np.ndarray,
        A_seq: np.ndarray,
        B_seq: np.ndarray,
        u_lo: np.ndarray,
        u_hi: np.ndarray,
        row_lo: np.ndarray | None = None,
        row_hi: np.ndarray | None = None,
    ) -> TubeStep:
        """One step.

        Parameters
        ----------
        x : numpy.ndarray
            (n,) measured state.
        x_ref : numpy.ndarray
            (n,) reference (held over the horizon, eq. 38).
        A_seq : numpy.ndarray
            (N, n, n) nominal state matrices along θ̃(i|k), i = 0..N-1.
        B_seq : numpy.ndarray
            (N, n, m) nominal input matrices along θ̃(i|k), i = 0..N-1.
        u_lo : numpy.ndarray
            (m,) lower corner of the actuator box of the input u in this step's coordinates.
        u_hi : numpy.ndarray
            (m,) upper corner of that box.
        row_lo : numpy.ndarray, optional
            (r,) lower bounds of the ``input_rows`` on ũ(0|k) (required when there are such rows).
        row_hi : numpy.ndarray, optional
            (r,) upper bounds of the ``input_rows`` (required when there are such rows).

        Returns
        -------
        TubeStep
            What the step produced.
        """
        if self._n_input_rows and (row_lo is None or row_hi is None):
            raise ValueError("row_lo, row_hi: this MPC has input_rows; pass their bounds every step")
        if self._fused is not None:
            return self._fused_step(x, x_ref, A_seq, B_seq, u_lo, u_hi, row_lo, row_hi)
        N, m = self.N, self.m
        t0 = time.perf_counter()
        # Prediction matrices of x̃(1..N) = Φ x + Γ U (eq. 31 stacked), the tube (35) of A_K(i) = A(i) + B(i) K
        # under the boxes W(i|k), and the margins (36): ũ(i) ∈ U ⊖ K R(i), i = 0..N-1; x̃(i) ∈ X ⊖ R(i),
        # i = 1..N (the kernel's hull rows 1..N).
        W, xu_bound = self._disturbance_bounds()
        kern = self.kernel
        kern.predict(A_seq, B_seq, W)
        Gam, hull = kern.Gam, kern.hull
        # H = 2 (Γᵀ Q̄ Γ + R̄), f = 2 Γᵀ Q̄ (Φ x − r) into the solver's buffers, and the free response Φ x.
        kern.qp_data(x, x_ref)
        # The tightened bounds (36). A tube wider than the constraints empties the tightened sets: no robust
        # solution exists for the assumed bounds. The step then solves the nominal problem (no tightening)
        # and says so (status "tube_clamped"), rather than alternating between fallbacks. ``empty``: the box
        # itself excludes x's path (a lower bound above its upper bound on an input or a state row).
        clamped, empty = kern.bounds(u_lo, u_hi, self.tube)
        t_tight = time.perf_counter() - t0
        qp = self.qp
        nsr = self._n_state_rows
        qp.A[:nsr] = Gam[:nsr]
        if self._n_input_rows:
            qp.blower[nsr:], qp.bupper[nsr:] = row_lo, row_hi
        self.clamped_steps += clamped
        qp.update(f_changed=True, bounds_changed=True, H_changed=True, A_changed=True)
        res = qp.solve() if not empty else None
        qp_time = res.solve_time if res is not None else 0.0
        status = "tube_clamped" if clamped else "ok"
        self._terminal_tight = self.tube and not clamped
        if res is not None and res.status.ok and self._n_term:
            # A plan that meets the terminal rows without them solves the problem with them too (whose
            # feasible set is smaller and contains it); otherwise they are imposed.
            if not self._meets_terminal(res.x):
                self.terminal_solves += 1
                res_full = self.impose_terminal(res.x)
                qp_time += res_full.solve_time
                if res_full.status.ok:
                    res = res_full
                else:
                    # The state may start too far from the reference to reach X_f in N steps: the plan
                    # without the terminal rows is a degraded but still optimised step.
                    status = "no_terminal"
        self._solved_without_terminal = status == "no_terminal"
        if res is not None and res.status.ok:
            # The plan, and whether it and its tube stay within what W(i|k) assumed for them.
            Xn, exceeded = kern.nominal(res.x, check=xu_bound is not None and status == "ok")
            self.w_assumption_exceeded += exceeded
            U = res.x.reshape(N, m).copy()
            u = U[0].copy()
            self._shifted_in_a_row = 0
            if status != "ok":
                self.fallbacks[status] += 1
        else:
            U, Xn, u, status = self._fallback(x, x_ref, A_seq, B_seq, u_lo, u_hi)
            self.fallbacks[status] += 1
        # The hull goes straight into the kernel's buffer for the next step's W (its own is rewritten).
        self._prev_x, self._prev_u = Xn, U
        np.copyto(self.kernel.prev_hull, hull)
        return TubeStep(
            u=u,
            status=status,
            nominal_x=Xn,
            nominal_u=U,
            tube_lo=Xn - hull,
            tube_hi=Xn + hull,
            qp_time_s=qp_time,
            tighten_time_s=t_tight,
            tightened_empty=empty,
            clamped=clamped,
        )

    def _fused_step(self, x, x_ref, A_seq, B_seq, u_lo, u_hi, row_lo, row_hi) -> TubeStep:
        """:meth:`__call__` through :class:`FusedStep`: the same step in one compiled call."""
        t0 = time.perf_counter()
        kern = self.kernel
        if A_seq is not kern.A:
            np.copyto(kern.A, A_seq)
        if B_seq is not kern.B:
            np.copyto(kern.B, B_seq)
        if self._n_input_rows:
            nsr = self._n_state_rows
            self.qp.blower[nsr:], self.qp.bupper[nsr:] = row_lo, row_hi
        flags = self._fused.step(x, x_ref, u_lo, u_hi, self.qp_address)
        return self.complete(flags, time.perf_counter() - t0)

    @property
    def stage_s(self) -> np.ndarray | None:
        """(5,) wall time of the last compiled step's stages, s (:attr:`FusedStep.stage_s`: model terms,
        LPV model and monitors, tube and QP data, DAQP's update and solve, terminal check and plan); None
        without the fused step. Rewritten by every step."""
        return None if self._fused is None else self._fused.stage_s

    @property
    def workspace_address(self) -> int:
        """Address of the :class:`FusedStep` workspace, for compiled loops that run the step themselves
        and then call :meth:`complete` (0 without the fused step)."""
        return 0 if self._fused is None else self._fused.address

    def complete(self, flags: int, call_time_s: float) -> TubeStep:
        """The step's result after its compiled call (``tube_step``, or a loop's step that ran it): the
        rare paths, the terminal rows imposed and the fallback, and the :class:`TubeStep`.

        Parameters
        ----------
        flags : int
            The prepare flags or-ed with the solve flags shifted by ``LOOP_TUBE_SHIFT``.
        call_time_s : float
            Wall time of the compiled call, s (reported as the step's ``tighten_time_s``; its
            ``qp_time_s`` is DAQP's own).

        Returns
        -------
        TubeStep
            What the step produced; x, the reference and the input box are those the call wrote into
            the kernel's buffers.
        """
        fused, kern = self._fused, self.kernel
        solved = flags >> LOOP_TUBE_SHIFT
        clamped, empty = bool(flags & PREPARE_CLAMPED), bool(flags & PREPARE_EMPTY)
        self.clamped_steps += clamped
        qp_time = 0.0 if empty else self._compiled_qp.solve_time
        status = "tube_clamped" if clamped else "ok"
        tight = self._terminal_tight = self.tube and not clamped
        if solved & SOLVE_OK:
            left = bool(solved & SOLVE_LEFT_ASSUMED)
            if solved & SOLVE_TERMINAL_UNMET:
                self.terminal_solves += 1
                res_full = self.impose_terminal(self.qp.solution)
                qp_time += res_full.solve_time
                solution = self._solution
                if res_full.status.ok:
                    solution = res_full.x.ctypes.data
                else:
                    status = "no_terminal"
                check = bool(flags & PREPARE_ASSUMED) and status == "ok"
                left = bool(fused.finish(solution, False, tight, check) & FINISH_LEFT_ASSUMED)
            self._solved_without_terminal = status == "no_terminal"
            self.w_assumption_exceeded += left
            self._shifted_in_a_row = 0
            if status != "ok":
                self.fallbacks[status] += 1
            plan = fused.out_x.copy()  # this step's own arrays: the next step rewrites the buffer
            Xn, lo, hi = plan[0], plan[1], plan[2]  # (indexing: unpacking iterates, at twice the cost)
            U = fused.out_u.copy()
            u = U[0]
        else:
            self._solved_without_terminal = False
            U, Xn, u, status = self._fallback(kern.x, kern.x_ref, kern.A, kern.B, kern.u_lo, kern.u_hi)
            self.fallbacks[status] += 1
            fused.keep(Xn, U)
            hull = kern.hull
            lo, hi = Xn - hull, Xn + hull
        self._prev_x, self._prev_u = Xn, U
        return filled(
            TubeStep,
            u=u,
            status=status,
            nominal_x=Xn,
            nominal_u=U,
            tube_lo=lo,
            tube_hi=hi,
            qp_time_s=qp_time,
            tighten_time_s=call_time_s,
            tightened_empty=empty,
            clamped=clamped,
        )

    def _terminal_offsets(self, rows: slice | np.ndarray = slice(None)) -> np.ndarray:
        """This step's offsets of X_f ⊖ R(N) (at least 10 % of X_f's: the tightened X_f may be empty), or
        X_f's own on steps without tightening; of the terminal rows ``rows`` (default all)."""
        if not self._terminal_tight:
            return self._ff[rows]
        Ff, ff = self._Ff[rows], self._ff[rows]
        return np.maximum(tighten_box(Ff, ff, self.kernel.G[self.N]), self._ff_floor[rows])

    def _meets_terminal(self, U: np.ndarray) -> bool:
        """Whether the plan U (N m,) ends in X_f ⊖ R(N) centred on the reference (tracking: X_f is the LQR's
        invariant set of the error), F_f (x̃(N) − r) <= offsets + TERMINAL_CHECK_TOL.

        The interval hull of R(N) bounds its support along every row, so max(f_f − |F_f| hull(N), 10 % of
        f_f) is a lower bound of each offset; only the rows above it get the zonotope's exact support."""
        kern, n = self.kernel, self.n
        e, lhs, lower, ok = self._terminal_e, self._terminal_lhs, self._terminal_lower, self._terminal_ok
        np.matmul(kern.Gam[-n:], U, out=e)
        e += kern.free[-n:]
        e -= self._terminal_ref
        np.matmul(self._Ff, e, out=lhs)
        if not self._terminal_tight:
            return bool(np.less_equal(lhs, self._ff_tol, out=ok).all())
        np.matmul(self._abs_Ff, kern.hull[self.N], out=lower)
        np.subtract(self._ff_tol, lower, out=lower)
        np.maximum(lower, self._ff_floor_tol, out=lower)
        if np.less_equal(lhs, lower, out=ok).all():
            return True
        rows = np.flatnonzero(~ok)
        return bool(np.all(lhs[rows] <= self._terminal_offsets(rows) + TERMINAL_CHECK_TOL))

    def impose_terminal(self, U: np.ndarray) -> QPResult:
        """Solve this step's QP with x̃(N) ∈ X_f ⊖ R(N) imposed, by cutting planes.

        Of the rows of X_f ⊖ R(N) that the plan U leaves, the n it leaves by most (the largest first) are
        added to ``qp_cut``, which is solved again, until a plan meets every row to
        :data:`TERMINAL_CHECK_TOL`. The problem with some of the rows has a feasible set that contains the
        one with all of them: its optimum, once it meets them all, is the optimum with them all, and when
        it is infeasible, so is the problem with them all. After :data:`TERMINAL_CUT_ROUNDS` rounds the
        whole set is imposed at once (``qp_terminal``). A step's first round starts cold (the rows of
        ``qp_cut`` stood for other rows at the last step); the later rounds start from the previous
        round's working set. Compiled, the rounds are one call (``tube_cut.c``, :class:`TerminalCut`).

        Parameters
        ----------
        U : numpy.ndarray
            (N m,) the plan without the terminal rows (this step's ``qp`` solution).

        Returns
        -------
        QPResult
            The last solve's status and plan (``x``: U itself, or a solver's buffer, valid until its next
            solve), the iterations and DAQP's solve time summed over the step's solves.
        """
        cut = self._cut_compiled if self._terminal_cut is not None else self._cut_numpy
        res, rounds, exhausted = cut(U)
        self.terminal_rounds += rounds
        if not exhausted:
            return res
        self.terminal_full += 1
        full = self._solve(self._terminal_problem(), self._compiled_terminal, cold=False)
        iterations, solve_time = res.iterations + full.iterations, res.solve_time + full.solve_time
        return QPResult(full.x, full.status, iterations, solve_time)

    def _cut_compiled(self, U: np.ndarray) -> tuple[QPResult, int, bool]:
        """:meth:`_cut_numpy` as one compiled call."""
        cut = self._terminal_cut
        outcome = cut(U.ctypes.data, self._terminal_tight)
        rounds = cut.rounds
        status = self._compiled_cut.result().status if rounds else QPStatus.OPTIMAL
        x = self.qp_cut.solution if rounds else U
        return QPResult(x, status, cut.iterations, cut.solve_time), rounds, outcome == CUT_FULL

    def _cut_numpy(self, U: np.ndarray) -> tuple[QPResult, int, bool]:
        """The rounds of :meth:`impose_terminal`: their last result (the iterations and solve times
        summed), how many there were, and whether they ran out before a plan met every row."""
        kern, n, Ff = self.kernel, self.n, self._Ff
        cut, rows = self.qp_cut, self._cut
        e, v, g = self._terminal_e, self._terminal_lhs, self._terminal_rhs
        self._terminal_bounds(g)
        gam_N = kern.Gam[-n:]
        self._copy_rows(cut, rows)
        used, rounds, iterations, solve_time, status = rows.start, 0, 0, 0.0, QPStatus.OPTIMAL
        exhausted = False
        while True:
            np.matmul(gam_N, U, out=e)
            np.matmul(Ff, e, out=v)
            v -= g
            left = np.flatnonzero(v > TERMINAL_CHECK_TOL)
            if left.size == 0:
                break
            if used == rows.stop:
                exhausted = True
                break
            take = left[np.argsort(-v[left], kind="stable")[: min(self._cut_per_round, rows.stop - used)]]
            new = slice(used, used + take.size)
            np.matmul(Ff[take], gam_N, out=cut.A[new])
            cut.bupper[new] = g[take]
            cut.blower[new] = -1e30
            if used == rows.start:  # the rows not cut yet: the first one again, unbounded (never active)
                cut.A[new.stop : rows.stop] = cut.A[used]
                cut.bupper[new.stop : rows.stop] = 1e30
                cut.blower[new.stop : rows.stop] = -1e30
            res = self._solve(cut, None, cold=used == rows.start)
            used, rounds, status = new.stop, rounds + 1, res.status
            iterations, solve_time = iterations + res.iterations, solve_time + res.solve_time
            if not status.ok:
                break
            U = res.x
        return QPResult(U, status, iterations, solve_time), rounds, exhausted

    @staticmethod
    def _solve(qp: DenseQP, compiled: CompiledDAQP | None, cold: bool) -> QPResult:
        """Solve ``qp`` with the numbers in its buffers: through ``compiled`` (the C API) when given, else
        the Python binding; ``cold``: from the setup's constraint states, not the last working set."""
        if compiled is not None:
            return compiled.solve(matrices=True, cold=cold)
        if cold:
            qp.reset()
        else:
            qp.update(f_changed=True, bounds_changed=True, H_changed=True, A_changed=True)
        return qp.solve()

    def _copy_rows(self, target: DenseQP, between: slice) -> None:
        """``qp``'s H, f, bounds and rows into ``target``, whose rows ``between`` are left to the caller."""
        qp, nsr = self.qp, self._n_state_rows
        np.copyto(target.H, qp.H)
        np.copyto(target.f, qp.f)
        np.copyto(target.lb, qp.lb)
        np.copyto(target.ub, qp.ub)
        target.A[:nsr] = qp.A[:nsr]
        for mine, theirs in ((target.blower, qp.blower), (target.bupper, qp.bupper)):
            mine[:nsr] = theirs[:nsr]
            mine[between.stop :] = theirs[nsr:]

    def _terminal_bounds(self, out: np.ndarray) -> None:
        """The upper bounds of the terminal rows F_f Γ_N U <= g into ``out`` (n_term,):
        g = offsets + F_f (r − Φ_N x), with x̃(N) = Φ_N x + Γ_N U (``tube_cut.c`` sums in the same order)."""
        e = self._terminal_e
        np.subtract(self._terminal_ref, self.kernel.free[-self.n :], out=e)
        np.matmul(self._Ff, e, out=out)
        out += self._terminal_offsets()

    def _terminal_problem(self) -> DenseQP:
        """``qp_terminal`` with this step's numbers: ``qp``'s H, f, bounds and rows, and the terminal rows
        F_f Γ_N U <= g (:meth:`_terminal_bounds`; written into its buffers; DAQP is not updated here)."""
        full, term = self.qp_terminal, self._term
        self._copy_rows(full, term)
        np.matmul(self._Ff, self.kernel.Gam[-self.n :], out=full.A[term])
        self._terminal_bounds(full.bupper[term])
        full.blower[term] = -1e30
        return full

    def problem(self) -> DenseQP:
        """The QP the last step's plan solves, its numbers up to date until the next step (for checks
        against a second solver): ``qp_terminal`` where there are terminal rows, also when ``qp``'s plan
        met them without them; ``qp`` where there are none or the step dropped them ('no_terminal')."""
        if self.qp_terminal is None or self._solved_without_terminal:
            return self.qp
        return self._terminal_problem()

    def _disturbance_bounds(self) -> tuple[np.ndarray, np.ndarray | None]:
        """W(i|k), i = 0..N-1, as (N, n) half-widths, and the |x|, |u| bounds it assumed.

        Over the whole envelope the tube empties the tightened input sets for the paper's
        UAM (see :func:`design_tube`'s report), so w is bounded over the operating region actually used:
        the previous step's nominal trajectory plus its tube, shifted by one step, within [5 %, 100 %] of
        the envelope. Whether the new plan stays within what was assumed is counted in
        ``w_assumption_exceeded``. Both arrays are work buffers, overwritten by the next step.
        """
        if not self.tube:
            return self._w_zero, None
        if self._prev_x is None:
            return self._W_env, None
        # The previous plan shifted by one step: x̃(1..N|k-1) and its tube (already in the kernel's
        # prev_hull); ũ(1..N-1|k-1), the last repeated, capped by the envelope: the tube feeds the next
        # step's bound, which without a cap grows geometrically (measured: 1e125 after 6 s on the arm).
        kern = self.kernel
        kern.disturbance(self._prev_x, kern.prev_hull, self._prev_u)
        return kern.W, kern.xu

    def _fallback(self, x, x_ref, A_seq, B_seq, u_lo, u_hi):
        """Shifted previous nominal input + ancillary feedback, else LQR around the reference."""
        N, n = self.N, self.n
        # The shifted plan is a plan for at most N steps; after that only feedback is left.
        if self._prev_u is not None and self._shifted_in_a_row < N:
            self._shifted_in_a_row += 1
            U = np.vstack([self._prev_u[1:], self._prev_u[-1:]])
            u = np.clip(U[0] + self.K @ (x - self._prev_x[1]), u_lo, u_hi)
            status = "fallback_shifted"
        else:
            # Input that holds x_ref under the current model, plus LQR feedback.
            u_ss = np.linalg.lstsq(B_seq[0], x_ref - A_seq[0] @ x_ref, rcond=None)[0]
            u = np.clip(u_ss + self.K @ (x - x_ref), u_lo, u_hi)
            U = np.tile(u, (N, 1))
            status = "fallback_lqr"
        Xn = np.zeros((N + 1, n))
        Xn[0] = x
        for i in range(N):
            Xn[i + 1] = A_seq[i] @ Xn[i] + B_seq[i] @ U[i]
        return U, Xn, u, status


def loop_code_path(compiled: bool, mpc: TubeLPVMPC) -> str:
    """Which implementation a tube loop runs, for records and benchmarks.

    Parameters
    ----------
    compiled : bool
        The loop's period is one compiled call (its model and LPV evaluation included).
    mpc : TubeLPVMPC
        The loop's MPC.

    Returns
    -------
    str
        ``"compiled"`` (one compiled call per step, the solve included), ``"compiled-mpc"`` (the tube MPC's
        step one compiled call, the model and LPV evaluation stage by stage), ``"stages-c"`` (stage by
        stage, each stage's arithmetic in C, DAQP through its Python binding) or ``"numpy"``.
    """
    if compiled:
        return "compiled"
    if mpc.fused:
        return "compiled-mpc"
    return "stages-c" if mpc.kernel.compiled else "numpy"


def loop_info(
    t0: float, step: TubeStep, sample: object, rate_exceeded: bool, lpv_time_s: float, **details: object
) -> LoopInfo:
    """A tube loop's :class:`~aeromanip.controllers.contracts.LoopInfo` for its step ``step``.

    Parameters
    ----------
    t0 : float
        ``time.perf_counter()`` at the loop call's start, s.
    step : TubeStep
        The MPC's step.
    sample : TubeSample or None
        The tube's cross-section at the measured state (``details["tube_now"]``).
    rate_exceeded : bool
        The rate monitor's verdict.
    lpv_time_s : float
        ``details["lpv_time_s"]``, s.
    **details : object
        The loop's further details.

    Returns
    -------
    LoopInfo
        Status and fallback from the step, the wall time since ``t0``.
    """
    elapsed = time.perf_counter() - t0
    details = {
        "tube": step,
        "tube_now": sample,
        "rate_exceeded": rate_exceeded,
        "lpv_time_s": lpv_time_s,
    } | details
    return filled(
        LoopInfo,
        solve_time_s=elapsed,
        status=step.status,
        fallback=step.status.startswith("fallback"),
        details=details,
    )
