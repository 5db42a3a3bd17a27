"""H-polytopes P = {x : F x <= f} with the few operations the tube MPC needs.

Everything here is either closed form (intersection, affine preimage, Pontryagin difference against a
set with a known support function), HiGHS LPs (emptiness, support) or, for redundancy, Qhull's vertices:
a row is redundant iff its maximum over the vertices (where the LP would find its optimum) is below its
offset, and the rows Qhull reports as facets are the non-redundant ones. In the terminal-set iteration
that is 15-25 times faster than one LP per row and gives the same sets; where Qhull cannot be used (one
dimension, a set too thin for a safe interior point, a Qhull failure) the LPs decide.
:meth:`HPolytope.vertices` (brute force) exists for 2-D/3-D tests.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection, QhullError

from aeromanip.sets.zonotope import Zonotope

__all__ = ["HPolytope", "SetError", "EmptySetError", "NotConvergedError", "inner_box"]


#: How far (a distance: rows are unit-norm) a point that an LP found in P must violate a row to prove,
#: without an LP of its own, that the row cuts P: 1e3 x the redundancy tolerance, 10 x HiGHS's primal
#: feasibility tolerance (1e-7), so the verdict is the row's own LP's.
WITNESS_MARGIN = 1e-6


#: Smallest Chebyshev radius (a distance) at which Qhull's vertices decide redundancy: Qhull needs a point
#: strictly inside P, and a thinner set is left to the LPs.
QHULL_MIN_RADIUS = 1e-7

#: Vertices times rows evaluated at once when the vertices decide redundancy (bounds the memory to
#: 8 bytes times this).
_BLOCK = 4_000_000


class SetError(RuntimeError):
    """A set computation failed (empty result, LP failure, no convergence)."""


class EmptySetError(SetError):
    """The computed set is empty (e.g. the tube is larger than the constraints)."""


class NotConvergedError(SetError):
    """An iterative set computation did not terminate within its iteration budget."""


def _lp_max(c: np.ndarray, F: np.ndarray, f: np.ndarray) -> tuple[int, float, np.ndarray | None]:
    """``max c·x s.t. F x <= f`` by HiGHS; returns ``(status, value, argmax)`` (scipy status codes)."""
    res = linprog(-c, A_ub=F, b_ub=f, bounds=(None, None), method="highs")
    if res.status == 0:
        return 0, float(-res.fun), res.x
    return int(res.status), np.inf if res.status == 3 else np.nan, None


@dataclass(frozen=True)
class _Vertices:
    """Qhull's view of a bounded, full-dimensional polytope: ``points`` (v, n) its vertices, ``facets``
    the indices of its rows that are facets (the non-redundant ones)."""

    points: np.ndarray
    facets: np.ndarray


def _max_over(points: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``max_v F_r · points_v`` for every row r of ``F`` (k,), in blocks of about ``_BLOCK`` products."""
    rows = max(1, _BLOCK // max(1, points.shape[0]))
    return np.concatenate(
        [(points @ F[i : i + rows].T).max(axis=0) for i in range(0, F.shape[0], rows)] or [np.empty(0)]
    )


def _qhull_vertices(
    F: np.ndarray, f: np.ndarray, centre: np.ndarray | None, radius: float
) -> _Vertices | None:
    """The vertices of ``{x : F x <= f}`` around ``centre`` (its Chebyshev centre, radius ``radius``), or
    None where Qhull cannot be trusted: dimension 1, unbounded or thin sets, a Qhull error, or vertices
    that violate a row by more than 1e-7 (a precision failure)."""
    if F.shape[1] < 2 or centre is None or not radius >= QHULL_MIN_RADIUS:
        return None
    try:
        hs = HalfspaceIntersection(np.hstack([F, -f[:, None]]), centre)
    except (QhullError, ValueError):
        return None
    points = hs.intersections
    if not np.all(np.isfinite(points)) or np.any(_max_over(points, F) > f + 1e-7):
        return None
    return _Vertices(points, np.unique(np.concatenate([np.asarray(d) for d in hs.dual_facets])))


def inner_box(F: np.ndarray, f: np.ndarray, margin: float = 1e-9) -> np.ndarray:
    """Half-widths h of a box centred at the origin, ``{x : |x_r| <= h_r}``, inside ``{x : F x <= f}``.

    The box has the proportions of the axis intercepts b_r = min_j f_j / |F_jr| (the largest |x_r| that
    no row forbids on its own), scaled by α = min_j f_j / (|F_j| b) so that every row holds at every vertex:
    for x in the box, F_j x <= |F_j| h <= (1 - margin) f_j. The margin is far above the round-off of a
    6-term dot product, so a point inside the box passes a check ``F_j x <= f_j`` done in floating point
    too. Closed form, O(r n); a sufficient test of membership in a polytope of many rows.

    Parameters
    ----------
    F : numpy.ndarray
        (r, n) the rows.
    f : numpy.ndarray
        (r,) their offsets.
    margin : float, default 1e-9
        Relative slack kept from every row.

    Returns
    -------
    numpy.ndarray
        (n,) the half-widths; ``inf`` on a coordinate no row involves; all -1 (an empty box: no point
        passes) where some offset is not positive, the origin then not strictly inside.
    """
    F, f = np.asarray(F, dtype=float), np.asarray(f, dtype=float).reshape(-1)
    n = F.shape[1]
    if np.any(~(f > 0.0)):
        return np.full(n, -1.0)
    absF = np.abs(F)
    with np.errstate(divide="ignore"):  # f_j / 0 = inf: a row does not bound a coordinate it leaves out
        intercept = np.min(f[:, None] / absF, axis=0, initial=np.inf)
        free = np.isinf(intercept)
        alpha = np.min(f / (absF[:, ~free] @ intercept[~free]), initial=1.0)
    return np.where(free, np.inf, alpha * (1.0 - margin) * intercept)


@dataclass(frozen=True)
class HPolytope:
    """Polyhedron ``{x : F x <= f}`` (bounded in all uses here, but not required by the type).

    Parameters
    ----------
    F : ndarray, shape (r, n)
        Constraint normals as rows.
    f : ndarray, shape (r,)
        Offsets.
    """

    F: np.ndarray
    f: np.ndarray

    def __post_init__(self) -> None:
        F = np.asarray(self.F, dtype=float)
        f = np.asarray(self.f, dtype=float).reshape(-1)
        if F.ndim != 2 or F.shape[0] != f.shape[0]:
            raise ValueError(f"HPolytope: F {F.shape} and f {f.shape} do not match")
        object.__setattr__(self, "F", F)
        object.__setattr__(self, "f", f)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def box(cls, lo: np.ndarray, hi: np.ndarray) -> HPolytope:
        """``{x : lo <= x <= hi}`` as rows ``[I; -I] x <= [hi; -lo]``.

        Infinite bounds are dropped (those sides are unconstrained).

        Parameters
        ----------
        lo : ndarray, shape (n,)
            Lower bounds; ``-inf`` leaves a side open.
        hi : ndarray, shape (n,)
            Upper bounds; ``inf`` leaves a side open.

        Returns
        -------
        HPolytope
            The box, one row per finite bound.
        """
        lo = np.asarray(lo, dtype=float).reshape(-1)
        hi = np.asarray(hi, dtype=float).reshape(-1)
        if lo.shape != hi.shape:
            raise ValueError("box: lo and hi differ in shape")
        n = lo.shape[0]
        F = np.vstack([np.eye(n), -np.eye(n)])
        f = np.concatenate([hi, -lo])
        keep = np.isfinite(f)
        return cls(F[keep], f[keep])

    # ------------------------------------------------------------------ properties
    @property
    def dim(self) -> int:
        """Ambient dimension ``n``."""
        return int(self.F.shape[1])

    @property
    def n_rows(self) -> int:
        """Number of inequalities ``r``."""
        return int(self.F.shape[0])

    def _vertex_view(self) -> _Vertices | None:
        """Qhull's vertices of P (:func:`_qhull_vertices`), computed once per polytope (None: use LPs)."""
        if "_qhull" not in self.__dict__:  # frozen: the cache goes straight into the instance dict
            centre, radius = self.chebyshev_ball()
            self.__dict__["_qhull"] = _qhull_vertices(self.F, self.f, centre, radius)
        return self.__dict__["_qhull"]

    def __getstate__(self) -> dict:
        """Pickle F and f only (the vertex cache is recomputed on demand)."""
        return {"F": self.F, "f": self.f}

    # ------------------------------------------------------------------ closed-form operations
    def contains(self, x: np.ndarray, tol: float = 1e-9) -> bool | np.ndarray:
        """Membership ``F x <= f + tol``.

        Parameters
        ----------
        x : ndarray, shape (n,) or (k, n)
            One point, or ``k`` points as rows.
        tol : float, default 1e-9
            Slack allowed on every row.

        Returns
        -------
        bool or ndarray of bool, shape (k,)
            A bool for one point, an array for ``k`` points.
        """
        x = np.asarray(x, dtype=float)
        ok = np.all(x @ self.F.T <= self.f + tol, axis=-1)
        return bool(ok) if x.ndim == 1 else ok

    def intersect(self, other: HPolytope) -> HPolytope:
        """``P ∩ other`` by stacking rows (may contain redundant rows).

        Parameters
        ----------
        other : HPolytope
            Polytope of the same dimension.

        Returns
        -------
        HPolytope
            The intersection.
        """
        if other.dim != self.dim:
            raise ValueError(f"intersect: dimensions {self.dim} and {other.dim} differ")
        return HPolytope(np.vstack([self.F, other.F]), np.concatenate([self.f, other.f]))

    def affine_preimage(self, A: np.ndarray, b: np.ndarray | None = None) -> HPolytope:
        """``{x : A x + b ∈ P} = {x : F A x <= f - F b}``.

        Parameters
        ----------
        A : ndarray, shape (n, p)
            Linear part of the map.
        b : ndarray, shape (n,), optional
            Offset of the map; zero when None.

        Returns
        -------
        HPolytope
            The preimage, in dimension ``p``.
        """
        A = np.asarray(A, dtype=float)
        f = self.f if b is None else self.f - self.F @ np.asarray(b, dtype=float)
        return HPolytope(self.F @ A, f)

    def pontryagin_diff(self, Z: Zonotope | np.ndarray) -> HPolytope:
        """``P ⊖ Z = {x : x + Z ⊆ P}`` with rows ``F_r x <= f_r - h_Z(F_r)``.

        Exact for an H-polytope minus any compact set (the rows of ``P`` stay the rows of the result).

        Parameters
        ----------
        Z : Zonotope, or ndarray of shape (n, m)
            A zonotope, or a generator matrix of a zonotope centered at the origin.
        """
        if isinstance(Z, Zonotope):
            h = Z.support(self.F)
        else:
            h = np.abs(self.F @ np.asarray(Z, dtype=float)).sum(axis=1)
        return HPolytope(self.F, self.f - h)

    def normalized(self) -> HPolytope:
        """Same set with unit-norm rows; all-zero rows (``0 <= f_r``) are dropped if satisfied.

        Raises
        ------
        EmptySetError
            If a zero row has ``f_r < 0`` (the set is empty).
        """
        norms = np.linalg.norm(self.F, axis=1)
        zero = norms <= 1e-14
        if np.any(self.f[zero] < -1e-12):
            raise EmptySetError(f"a zero row has offset {self.f[zero].min():.3g} < 0: the set is empty")
        keep = ~zero
        return HPolytope(self.F[keep] / norms[keep, None], self.f[keep] / norms[keep])

    # ------------------------------------------------------------------ LP-based operations
    def support(self, d: np.ndarray) -> float:
        """``h_P(d) = max_{x∈P} d·x`` (one HiGHS LP).

        Parameters
        ----------
        d : ndarray, shape (n,)
            Direction.

        Returns
        -------
        float
            The support value; ``inf`` if unbounded, ``-inf`` if P is empty.

        Raises
        ------
        SetError
            If the LP fails otherwise.
        """
        status, val, _ = _lp_max(np.asarray(d, dtype=float), self.F, self.f)
        if status == 2:
            return -np.inf
        if status not in (0, 3):
            raise SetError(f"support LP failed with status {status}")
        return val

    def chebyshev_ball(self) -> tuple[np.ndarray | None, float]:
        """Largest inscribed ball: ``max ρ s.t. F_r x + ρ ||F_r|| <= f_r`` with ``ρ`` free in sign.

        A free ``ρ`` makes a negative optimum the (scaled) violation of the least-violated point,
        so emptiness and the margin come out of one LP.

        Returns
        -------
        center : ndarray, shape (n,), or None
            ``None`` if the LP is unbounded (unbounded set).
        radius : float
            ``inf`` for an unbounded set; negative iff the set is empty.
        """
        P = self.normalized()
        n = self.dim
        if P.n_rows == 0:
            return None, np.inf
        A = np.hstack([P.F, np.ones((P.n_rows, 1))])
        c = np.zeros(n + 1)
        c[-1] = 1.0
        status, val, x = _lp_max(c, A, P.f)
        if status == 3:
            return None, np.inf
        if status != 0:
            raise SetError(f"Chebyshev LP failed with status {status}")
        return x[:n], val

    def is_empty(self, tol: float = 1e-9) -> bool:
        """True iff the Chebyshev radius is below ``-tol``: no x has ``F_r x <= f_r + tol`` for all unit rows.

        Lower-dimensional but nonempty sets (radius 0) count as nonempty.

        Parameters
        ----------
        tol : float, default 1e-9
            Slack allowed on every unit-norm row.

        Returns
        -------
        bool
            Whether the set is empty.
        """
        try:
            _, radius = self.chebyshev_ball()
        except EmptySetError:
            return True
        return bool(radius < -tol)

    def redundant_mask(
        self, F_new: np.ndarray, f_new: np.ndarray, tol: float = 1e-9, method: str = "auto"
    ) -> np.ndarray:
        """Which rows ``F_new x <= f_new`` are implied by ``P``; ``P`` must be nonempty and, for the
        vertices to decide, bounded.

        Parameters
        ----------
        F_new : ndarray, shape (k, n)
        f_new : ndarray, shape (k,)
        tol : float
            A row is redundant if ``max_{x∈P} F_new_r x <= f_new_r + tol`` (rows of unit norm make this a
            distance).
        method : {"auto", "lp"}
            "auto": the maximum over Qhull's vertices of P where they are available, else LPs; "lp": at
            most one HiGHS LP per row (the reference the vertices are tested against).

        Returns
        -------
        ndarray of bool, shape (k,)
        """
        F_new = np.atleast_2d(np.asarray(F_new, dtype=float))
        f_new = np.asarray(f_new, dtype=float).reshape(-1)
        view = self._vertex_view() if method == "auto" else None
        if view is not None:
            return _max_over(view.points, F_new) <= f_new + tol
        out = np.zeros(F_new.shape[0], dtype=bool)
        undecided = np.ones(F_new.shape[0], dtype=bool)
        for k in range(F_new.shape[0]):
            if not undecided[k]:
                continue
            # The extra row F_new_k x <= f_new_k + 1 keeps the LP bounded without changing the verdict.
            F = np.vstack([self.F, F_new[k]])
            f = np.append(self.f, f_new[k] + 1.0)
            status, val, x = _lp_max(F_new[k], F, f)
            if status == 2:
                # P is nonempty, so the row cuts all of P away by more than 1: certainly not redundant.
                continue
            if status != 0:
                raise SetError(f"redundancy LP failed with status {status}")
            out[k] = val <= f_new[k] + tol
            # x is a point of P: a row it violates by more than WITNESS_MARGIN cuts P, and its own LP
            # would say so; such rows need none.
            undecided &= F_new @ x <= f_new + WITNESS_MARGIN
        return out

    def remove_redundant(self, tol: float = 1e-9, method: str = "auto") -> HPolytope:
        """Equivalent polytope without redundant rows (rows normalised to unit norm).

        Exact duplicates are merged first (keeping the smallest offset); then the facets Qhull reports
        are kept (``method`` "auto", where Qhull can be used: see :meth:`redundant_mask`), or each row is
        tested by one HiGHS LP against the rows still kept, so removals never interact wrongly ("lp").

        Parameters
        ----------
        tol : float, default 1e-9
            A row is redundant if the others keep it within ``tol`` (see :meth:`redundant_mask`); the set
            counts as empty if its Chebyshev radius is below ``-tol``.
        method : {"auto", "lp"}
            "auto": Qhull's facets where Qhull can be used, else LPs; "lp": one HiGHS LP per row.

        Returns
        -------
        HPolytope
            The same set with unit-norm, irredundant rows.

        Raises
        ------
        EmptySetError
            If the polytope is empty.
        """
        P = self.normalized()
        if P.n_rows == 0:
            return P
        # Merge duplicate normals: keep the tightest offset.
        key = np.round(P.F, 12)
        _, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        f_min = np.full(inv.max() + 1, np.inf)
        np.minimum.at(f_min, inv, P.f)
        first = np.unique(inv, return_index=True)[1]
        F, f = P.F[first], f_min[inv[first]]
        centre, radius = HPolytope(F, f).chebyshev_ball()
        if radius < -tol:
            raise EmptySetError(f"remove_redundant: the polytope is empty (Chebyshev radius {radius:.3g})")
        view = _qhull_vertices(F, f, centre, radius) if method == "auto" else None
        if view is not None:
            out = HPolytope(F[view.facets], f[view.facets])
            out.__dict__["_qhull"] = _Vertices(view.points, np.arange(view.facets.size))
            return out
        keep = np.ones(F.shape[0], dtype=bool)
        for k in range(F.shape[0]):
            keep[k] = False
            rest = HPolytope(F[keep], f[keep])
            if not rest.redundant_mask(F[k], f[k : k + 1], tol, method="lp")[0]:
                keep[k] = True
        return HPolytope(F[keep], f[keep])

    def vertices(self, tol: float = 1e-9) -> np.ndarray:
        """Vertices by brute force over all ``n``-subsets of rows. Tests only (n <= 3).

        Parameters
        ----------
        tol : float, default 1e-9
            Slack a candidate point may have on every row.

        Returns
        -------
        ndarray, shape (v, n)
            The vertices, duplicates (to 9 decimals) removed; (0, n) for an empty set.

        Raises
        ------
        ValueError
            If ``n > 3`` or the polytope has more than 60 rows.
        """
        n = self.dim
        if n > 3 or self.n_rows > 60:
            raise ValueError("vertices: only for small 2-D/3-D polytopes")
        pts = []
        for idx in itertools.combinations(range(self.n_rows), n):
            A = self.F[list(idx)]
            if abs(np.linalg.det(A)) < 1e-12:
                continue
            x = np.linalg.solve(A, self.f[list(idx)])
            if np.all(self.F @ x <= self.f + tol):
                pts.append(x)
        if not pts:
            return np.zeros((0, n))
        pts = np.array(pts)
        _, first = np.unique(np.round(pts, 9), axis=0, return_index=True)
        return pts[np.sort(first)]
