"""A thin, allocation-free wrapper of the DAQP dual active-set QP solver, shared by every MPC.

Every MPC of the cascade solves, each step, a dense QP whose Hessian and constraint matrix are fixed
and whose linear term and bounds change::

    minimize     0.5 x' H x + f' x
    subject to   lb     <= x   <= ub          (optional simple bounds, n)
                 blower <= A x <= bupper      (m general constraints)

:class:`DenseQP` sets the DAQP workspace up once (``daqp.Model.setup``: factorisation of H and the
LDP transform of A) and per step copies the new numbers into preallocated arrays and calls
``daqp.Model.update`` on them only. Measured here: ``update(f, bupper, blower)`` + ``solve`` ≈ 8 µs at
the LMPC size (24 variables, 64 constraints) against ≈ 10 µs for a fresh ``daqp.solve`` that refactors H.

A failure never raises to the caller: :meth:`DenseQP.solve` returns a :class:`QPResult` whose
``status`` says what happened (infeasible, iteration limit, bad data, solver exception, non-finite
output) so that the MPC can fall back to a safe command.
"""

from __future__ import annotations

import ctypes
import enum
import weakref
from dataclasses import dataclass

import daqp
import numpy as np

__all__ = [
    "QPStatus",
    "QPResult",
    "DenseQP",
    "CompiledDAQP",
    "DAQP_C_API",
    "SENSE_HARD",
    "SENSE_SOFT",
    "compiled_daqp_supported",
]

#: DAQP constraint-type flags (``sense``): an ordinary inequality, and a soft one (may be violated
#: at a quadratic cost of 1/rho_soft per unit² of violation, rho_soft a solver setting).
SENSE_HARD = 0
SENSE_SOFT = 8

# DAQP's unbounded-side convention: any |bound| >= 1e30 is treated as infinite.
_INF = 1e30


class QPStatus(enum.IntEnum):
    """Outcome of a QP solve. Values >= 1 are usable solutions (DAQP exit flags kept where they exist)."""

    OPTIMAL = 1
    SOFT_OPTIMAL = 2  # optimal, with some soft constraints violated
    INFEASIBLE = -1
    CYCLING = -2
    UNBOUNDED = -3
    ITERATION_LIMIT = -4
    NONCONVEX = -5
    OVERDETERMINED_INITIAL = -6
    TIME_LIMIT = -7
    UNSUPPORTED = -8
    INVALID_DATA = -100  # update() rejected the numbers (e.g. blower > bupper); nothing was solved
    NONFINITE = -101  # the solver returned NaN/inf (e.g. NaN in the data)
    SOLVER_ERROR = -102  # the solver raised an exception

    @property
    def ok(self) -> bool:
        """True when the solution can be used (optimal, possibly with softened constraints)."""
        return self >= 1  # int comparison (``self.value`` goes through the enum descriptor)

    @classmethod
    def from_exitflag(cls, flag: int) -> QPStatus:
        """The status of a DAQP exit flag.

        Parameters
        ----------
        flag : int
            DAQP's exit flag.

        Returns
        -------
        QPStatus
            The member of that value; ``SOLVER_ERROR`` for a flag no member has.
        """
        # A dict lookup: ``cls(int(flag))`` goes through the enum machinery (~1 µs per solve).
        return _STATUS_BY_FLAG.get(int(flag), cls.SOLVER_ERROR)


_STATUS_BY_FLAG = {s.value: s for s in QPStatus}


@dataclass(frozen=True)
class QPResult:
    """Result of :meth:`DenseQP.solve`.

    Attributes
    ----------
    x : numpy.ndarray
        (n,) solution. It is the solver's preallocated output buffer: the next ``solve`` overwrites it,
        copy it to keep it. Undefined (last content) when ``status.ok`` is False.
    status : QPStatus
        Outcome of the solve.
    iterations : int
        Active-set iterations (0 when nothing was solved).
    solve_time : float
        Solver-reported solve time, s (0.0 when nothing was solved).
    """

    x: np.ndarray
    status: QPStatus
    iterations: int
    solve_time: float


def _vec(a: object, n: int, name: str) -> np.ndarray:
    v = np.array(a, dtype=np.float64).reshape(-1)
    if v.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {v.shape}")
    return v


class DenseQP:
    """A dense QP set up once and updated in place each step (DAQP ``Model``).

    Parameters
    ----------
    H : numpy.ndarray
        (n, n) symmetric positive definite Hessian (fixed for the lifetime of the object).
    f : numpy.ndarray
        (n,) linear term.
    A : numpy.ndarray, optional
        (m, n) constraint matrix, or None for no general constraints.
    bupper : numpy.ndarray, optional
        (m,) upper bounds on ``A x``; None means +inf. Use +inf (or b >= 1e30) for one-sided rows.
    blower : numpy.ndarray, optional
        (m,) lower bounds on ``A x``; None means -inf. Use -inf (or b <= -1e30) for one-sided rows.
    lb : numpy.ndarray, optional
        (n,) simple lower bounds on x, or None for none (both or neither of ``lb``, ``ub``; -inf allowed
        entrywise).
    ub : numpy.ndarray, optional
        (n,) simple upper bounds on x, or None for none (+inf allowed entrywise).
    soft : numpy.ndarray, optional
        (m,) bool mask of general constraints that may be violated (DAQP soft constraints, penalised
        by 1/rho_soft per unit² of violation), or None for all hard.
    settings : dict, optional
        DAQP settings overriding the defaults, e.g. ``{"primal_tol": 1e-10, "iter_limit": 500}``.

    Notes
    -----
    The arrays ``f``, ``bupper``, ``blower`` (and ``lb``, ``ub``) are owned by the object and reused:
    :meth:`update` copies into them, so callers may also write into the views :attr:`f`,
    :attr:`bupper`, :attr:`blower`, :attr:`lb`, :attr:`ub` directly and then call ``update()`` with the
    matching ``*_changed`` flags (or no arguments to resend everything). DAQP copies data on
    ``update``: writing into the arrays alone changes nothing until ``update`` is called.
    """

    def __init__(
        self,
        H: np.ndarray,
        f: np.ndarray,
        A: np.ndarray | None = None,
        bupper: np.ndarray | None = None,
        blower: np.ndarray | None = None,
        *,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
        soft: np.ndarray | None = None,
        settings: dict | None = None,
    ):
        H = np.array(H, dtype=np.float64)
        n = H.shape[0]
        if H.shape != (n, n):
            raise ValueError(f"H: expected a square matrix, got shape {H.shape}")
        self.n = n
        self._H = np.ascontiguousarray(H)
        A = np.zeros((0, n)) if A is None else np.array(A, dtype=np.float64)
        if A.ndim != 2 or A.shape[1] != n:
            raise ValueError(f"A: expected shape (m, {n}), got {A.shape}")
        self.m = m = A.shape[0]
        self._A = np.ascontiguousarray(A)
        if (lb is None) != (ub is None):
            raise ValueError("lb and ub: give both or neither")
        self.n_bounds = ms = n if lb is not None else 0

        # DAQP convention: the first ms entries of bupper/blower are simple bounds on x[:ms].
        # Both bound vectors are rows of one array, so that clipping them is one pass.
        self._b = np.array([np.full(ms + m, _INF), np.full(ms + m, -_INF)])
        self._bu, self._bl = self._b[0], self._b[1]
        self._f = _vec(f, n, "f")
        self._x = np.zeros(n)
        self.lb, self.ub = self._bl[:ms], self._bu[:ms]
        self.blower, self.bupper = self._bl[ms:], self._bu[ms:]
        if ms:
            self.lb[:] = _vec(lb, n, "lb")
            self.ub[:] = _vec(ub, n, "ub")
        if bupper is not None:
            self.bupper[:] = _vec(bupper, m, "bupper")
        if blower is not None:
            self.blower[:] = _vec(blower, m, "blower")
        self._clip_inf()

        self._sense = np.zeros(ms + m, dtype=np.int32)
        if soft is not None:
            soft = np.asarray(soft, dtype=bool).reshape(-1)
            if soft.shape != (m,):
                raise ValueError(f"soft: expected shape ({m},), got {soft.shape}")
            self._sense[ms:][soft] = SENSE_SOFT

        self._model = daqp.Model()
        if settings:
            self._model.settings = dict(settings)
        self._data_ok = self._setup()

    @property
    def f(self) -> np.ndarray:
        """(n,) linear term buffer (write, then ``update(f_changed=True)``)."""
        return self._f

    @property
    def H(self) -> np.ndarray:
        """(n, n) Hessian buffer (write, then ``update(H_changed=True)``)."""
        return self._H

    @property
    def A(self) -> np.ndarray:
        """(m, n) constraint-matrix buffer (write, then ``update(A_changed=True)``)."""
        return self._A

    @property
    def settings(self) -> dict:
        """DAQP's settings as its model reports them (after the constructor's ``settings``)."""
        return self._model.settings

    def _clip_inf(self) -> None:
        # DAQP reads |b| >= 1e30 as infinite; numpy inf would poison its internal scaling.
        # np.clip(b, -_INF, _INF, out=b), whose values are max then min, without its Python dispatch.
        b = self._b
        np.minimum(np.maximum(b, -_INF, out=b), _INF, out=b)

    def _setup(self) -> bool:
        try:
            flag, _ = self._model.setup(self._H, self._f, self._A, self._bu, self._bl, self._sense)
        except Exception:  # noqa: BLE001 - a solver failure must not reach the control loop
            return False
        return flag >= 0

    def update(
        self,
        f: np.ndarray | None = None,
        bupper: np.ndarray | None = None,
        blower: np.ndarray | None = None,
        A: np.ndarray | None = None,
        *,
        H: np.ndarray | None = None,
        lb: np.ndarray | None = None,
        ub: np.ndarray | None = None,
        f_changed: bool = False,
        bounds_changed: bool = False,
        H_changed: bool = False,
        A_changed: bool = False,
    ) -> bool:
        """Copy new numbers into the preallocated arrays and refresh the solver.

        With no argument at all, f and the bounds are resent.

        Parameters
        ----------
        f : numpy.ndarray, optional
            (n,) new linear term.
        bupper : numpy.ndarray, optional
            (m,) new upper bounds of the general constraints.
        blower : numpy.ndarray, optional
            (m,) new lower bounds of the general constraints.
        A : numpy.ndarray, optional
            (m, n) new constraint matrix (costs a new LDP transform; avoid per step if fixed).
        H : numpy.ndarray, optional
            (n, n) new Hessian (costs a new factorisation; the LPV-MPCs need it every step).
        lb : numpy.ndarray, optional
            (n,) new simple lower bounds.
        ub : numpy.ndarray, optional
            (n,) new simple upper bounds.
        f_changed : bool, default False
            Resend :attr:`f`, written directly by the caller.
        bounds_changed : bool, default False
            Resend the bounds, written directly by the caller.
        H_changed : bool, default False
            Resend :attr:`H`, written directly by the caller.
        A_changed : bool, default False
            Resend :attr:`A`, written directly by the caller.

        Returns
        -------
        bool
            True when the solver accepted the data. When False the next :meth:`solve` reports
            ``QPStatus.INVALID_DATA`` without solving (DAQP would otherwise solve stale data).
        """
        send_f = f_changed or f is not None
        send_b = bounds_changed or not (bupper is None and blower is None and lb is None and ub is None)
        send_A = A_changed or A is not None
        send_H = H_changed or H is not None
        if not (send_f or send_b or send_A or send_H):
            send_f = send_b = True
        if f is not None:
            np.copyto(self._f, f)
        if bupper is not None:
            np.copyto(self.bupper, bupper)
        if blower is not None:
            np.copyto(self.blower, blower)
        if lb is not None:
            np.copyto(self.lb, lb)
        if ub is not None:
            np.copyto(self.ub, ub)
        if send_b:
            self._clip_inf()
        if A is not None:
            np.copyto(self._A, A)
        if H is not None:
            np.copyto(self._H, H)
        if not self._data_ok:
            # The workspace was never set up (or a previous setup failed): set up from scratch.
            self._data_ok = self._setup()
            return self._data_ok
        try:
            flag = self._model.update(
                H=self._H if send_H else None,
                f=self._f if send_f else None,
                A=self._A if send_A else None,
                bupper=self._bu if send_b else None,
                blower=self._bl if send_b else None,
            )
        except Exception:  # noqa: BLE001
            flag = -1
        self._data_ok = flag >= 0
        return self._data_ok

    def reset(self) -> None:
        """Set the solver up again from the buffers: the next solve starts from the constraint states of
        the setup, not from the last solve's working set, as after construction (so that a controller
        reset between runs gives the numbers of a new one)."""
        self._data_ok = self._setup()

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The whole upper and lower bound vectors as DAQP takes them, (n_bounds + m,) each: the simple
        bounds first (:attr:`ub`, :attr:`lb` are views of them), then :attr:`bupper`, :attr:`blower`."""
        return self._bu, self._bl

    @property
    def solution(self) -> np.ndarray:
        """(n,) the solution buffer every solve writes (a view: copy it to keep it)."""
        return self._x

    @property
    def x_address(self) -> int:
        """Address of the solution buffer :meth:`solve` writes (for compiled code that reads it)."""
        return self._x.ctypes.data

    def solve(self) -> QPResult:
        """Solve the current problem. Never raises; see :class:`QPStatus`."""
        if not self._data_ok:
            return QPResult(self._x, QPStatus.INVALID_DATA, 0, 0.0)
        try:
            x, _fval, flag, info = self._model.solve()
        except Exception:  # noqa: BLE001
            return QPResult(self._x, QPStatus.SOLVER_ERROR, 0, 0.0)
        status = QPStatus.from_exitflag(flag)
        if status.ok:
            self._x[:] = x
            if not np.isfinite(self._x).all():
                status = QPStatus.NONFINITE
        return QPResult(self._x, status, int(info["iterations"]), float(info["solve_time"]))

    def constraint_violation(self, x: np.ndarray) -> float:
        """Largest violation of the hard and soft constraints at ``x``.

        Parameters
        ----------
        x : numpy.ndarray
            (n,) candidate solution.

        Returns
        -------
        float
            The violation (>= 0), same units as the bounds.
        """
        ms = self.n_bounds
        v = 0.0
        if ms:
            v = max(v, float(np.max(x - self.ub)), float(np.max(self.lb - x)))
        if self.m:
            Ax = self._A @ x
            v = max(v, float(np.max(Ax - self.bupper)), float(np.max(self.blower - Ax)))
        return max(v, 0.0)


_P, _I, _D = ctypes.c_void_p, ctypes.c_int, ctypes.c_double


class _Problem(ctypes.Structure):
    """DAQP's problem type, as ``daqp_problem`` of ``kernels/daqp.c`` declares it."""

    _fields_ = [("n", _I), ("m", _I), ("ms", _I)] + [(k, _P) for k in ("H", "f", "A", "bupper", "blower")]
    _fields_ += [("sense", _P), ("break_points", _P), ("nh", _I), ("problem_type", _I)]


class _Result(ctypes.Structure):
    """DAQP's result type, as ``daqp_result`` declares it."""

    _fields_ = [("x", _P), ("lam", _P), ("fval", _D), ("soft_slack", _D)]
    _fields_ += [("exitflag", _I), ("iter", _I), ("nodes", _I), ("solve_time", _D), ("setup_time", _D)]


class _Call(ctypes.Structure):
    """``qp_call`` of ``kernels/daqp.c``."""

    _fields_ = [("qp", _Problem), ("res", _Result), ("work", _P)]
    _fields_ += [(k, _I) for k in ("ready", "allocated", "solved", "status")]
    _fields_ += [("sense0", _P), ("primal_tol", _D)]
    _fields_ += [
        (k, _P) for k in ("setup", "update", "solve", "allocate_settings", "free_workspace", "free_ldp")
    ]


#: The solver functions ``kernels/daqp.c`` calls, by the names the daqp extension exports.
_DAQP_FUNCTIONS = {
    "setup": "setup_daqp_main",
    "update": "daqp_update_ldp",
    "solve": "daqp_solve",
    "allocate_settings": "allocate_daqp_settings",
    "free_workspace": "free_daqp_workspace",
    "free_ldp": "free_daqp_ldp",
}


def _close(library: ctypes.CDLL, call: _Call) -> None:
    library.qp_close(ctypes.addressof(call))


#: The daqp release whose C API types ``kernels/daqp.c`` declares.
DAQP_C_API = "0.11.0"


def _daqp_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("daqp")
    except PackageNotFoundError:
        return "unknown"


_warned_daqp: list[str] = []


def compiled_daqp_supported() -> bool:
    """Whether the installed daqp is the release ``kernels/daqp.c`` was written for (else, once per
    process, a RuntimeWarning says that the compiled loops fall back to their NumPy path and how to fix
    it).

    Returns
    -------
    bool
        True for daqp :data:`DAQP_C_API`.
    """
    found = _daqp_version()
    if found == DAQP_C_API:
        return True
    if not _warned_daqp:
        _warned_daqp.append(found)
        import warnings

        warnings.warn(
            f"daqp {found} is installed; the compiled control loops call daqp {DAQP_C_API}'s C API and fall "
            f"back to their NumPy path (same results, slower): pip install daqp=={DAQP_C_API}",
            RuntimeWarning,
            stacklevel=2,
        )
    return False


class CompiledDAQP:
    """DAQP's C API over a :class:`DenseQP`'s buffers, for compiled code that solves within one call.

    A second DAQP workspace of the same problem, set up here and owned by C (``kernels/daqp.c``), with
    the functions of the daqp extension module the Python binding uses: compiled loops write the numbers
    into the DenseQP's buffers and call ``qp_solve`` on :attr:`address` themselves. Only the settings the
    project sets are carried over (``primal_tol``).

    Parameters
    ----------
    qp : DenseQP
        The problem (its buffers are the ones the solver reads and its solution buffer is written).
    library : ctypes.CDLL
        The controllers' compiled kernels (:func:`aeromanip.controllers.kernels.library`).

    Raises
    ------
    RuntimeError
        The solver could not set the problem up.
    """

    def __init__(self, qp: DenseQP, library: ctypes.CDLL):
        ext = ctypes.CDLL(daqp.__file__)
        m = qp.n_bounds + qp.m
        self._qp, self._lam = qp, np.zeros(max(m, 1))
        c = _Call()
        c.qp.n, c.qp.m, c.qp.ms = qp.n, m, qp.n_bounds
        c.qp.H, c.qp.f = qp._H.ctypes.data, qp._f.ctypes.data
        c.qp.A = qp._A.ctypes.data if qp.m else None
        c.qp.bupper, c.qp.blower = qp._bu.ctypes.data, qp._bl.ctypes.data
        c.sense0 = qp._sense.ctypes.data
        c.res.x, c.res.lam = qp._x.ctypes.data, self._lam.ctypes.data
        c.primal_tol = float(qp.settings.get("primal_tol"))
        for field, name in _DAQP_FUNCTIONS.items():
            setattr(c, field, ctypes.cast(getattr(ext, name), _P).value)
        self._c, self._ext = c, ext
        self._res = c.res  # a view of the struct's member: one attribute read per solve_time
        self.address = ctypes.addressof(c)
        self._solve, self._reset = library.qp_solve, library.qp_reset
        if not library.qp_open(self.address):
            library.qp_close(self.address)
            raise RuntimeError("DAQP could not set up the problem (its C API)")
        weakref.finalize(self, _close, library, c)  # the finalizer keeps the workspace's struct alive

    def reset(self) -> None:
        """Set the problem up again (as :meth:`DenseQP.reset`: the next solve is not warm-started)."""
        self._reset(self.address)

    def solve(self, matrices: bool = True, cold: bool = False) -> QPResult:
        """Hand the buffers' numbers over and solve (as :meth:`DenseQP.send` then :meth:`DenseQP.solve`).

        Parameters
        ----------
        matrices : bool, default True
            H and A changed too; False: f and the bounds only.
        cold : bool, default False
            With ``matrices``: start from the constraint states of the setup rather than from the last
            solve's working set (as after :meth:`reset`, without setting the problem up again), for rows
            whose meaning changed since that solve.

        Returns
        -------
        QPResult
            ``x`` is the DenseQP's solution buffer.
        """
        flag = self._solve(self.address, (63 if cold else 31) if matrices else 12, 1)
        return self.result(flag)

    @property
    def solve_time(self) -> float:
        """DAQP's reported time of the last solve, s (made here or by compiled code)."""
        return self._res.solve_time

    def result(self, flag: int | None = None) -> QPResult:
        """The outcome of the last solve (made here or by compiled code).

        Parameters
        ----------
        flag : int, optional
            What ``qp_solve`` returned (default: the status it kept).

        Returns
        -------
        QPResult
            Status, iterations and DAQP's solve time; ``x`` is the DenseQP's solution buffer.
        """
        c = self._c
        flag = c.status if flag is None else flag
        status = QPStatus.from_exitflag(flag)
        return QPResult(self._qp._x, status, int(c.res.iter), float(c.res.solve_time))
