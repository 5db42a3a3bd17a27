"""Zonotopes Z = {c + G xi : ||xi||_inf <= 1}.

Zonotopes are closed under the two operations the tube needs (linear maps and Minkowski sums), and
both are exact and cheap in generator form: a map multiplies the generators, a sum concatenates them.
The support function h_Z(d) = d·c + ||Gᵀd||_1 is closed form, which is what makes the constraint
tightening of eq. (36) a few matrix products instead of an online polytope operation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

__all__ = ["Zonotope", "ZonotopeHull"]


def _as_vector(x: object, name: str) -> np.ndarray:
    v = np.asarray(x, dtype=float)
    if v.ndim != 1:
        raise ValueError(f"{name}: expected a vector, got shape {v.shape}")
    return v


@dataclass(frozen=True)
class Zonotope:
    """Zonotope with center ``c`` and generator matrix ``G``.

    Parameters
    ----------
    center : ndarray, shape (n,)
        Center ``c``.
    generators : ndarray, shape (n, m)
        Generators as columns; ``m = 0`` is the single point ``{c}``.
    """

    center: np.ndarray
    generators: np.ndarray

    # Makes numpy defer ``M @ Z`` and ``v + Z`` to this class instead of treating Z as an object array.
    __array_ufunc__ = None

    def __post_init__(self) -> None:
        c = _as_vector(self.center, "center")
        G = np.asarray(self.generators, dtype=float)
        if G.ndim == 1 and G.size == 0:
            G = G.reshape(c.shape[0], 0)
        if G.ndim != 2 or G.shape[0] != c.shape[0]:
            raise ValueError(f"generators: expected shape ({c.shape[0]}, m), got {G.shape}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "generators", G)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def box(cls, lo: np.ndarray, hi: np.ndarray) -> Zonotope:
        """Axis-aligned box ``{x : lo <= x <= hi}`` with diagonal generators.

        Parameters
        ----------
        lo : ndarray, shape (n,)
            Lower bounds, ``lo <= hi``.
        hi : ndarray, shape (n,)
            Upper bounds.

        Returns
        -------
        Zonotope
            Center ``(lo + hi) / 2``, generators ``diag((hi - lo) / 2)``.
        """
        lo, hi = _as_vector(lo, "lo"), _as_vector(hi, "hi")
        if lo.shape != hi.shape or np.any(lo > hi):
            raise ValueError("box: need lo <= hi of equal shape")
        return cls((lo + hi) / 2.0, np.diag((hi - lo) / 2.0))

    @classmethod
    def point(cls, c: np.ndarray) -> Zonotope:
        """The singleton ``{c}``.

        Parameters
        ----------
        c : ndarray, shape (n,)
            The point.

        Returns
        -------
        Zonotope
            Center ``c``, no generators.
        """
        c = _as_vector(c, "c")
        return cls(c, np.zeros((c.shape[0], 0)))

    # ------------------------------------------------------------------ properties
    @property
    def dim(self) -> int:
        """State dimension ``n``."""
        return int(self.center.shape[0])

    @property
    def order(self) -> int:
        """Number of generators ``m``."""
        return int(self.generators.shape[1])

    # ------------------------------------------------------------------ operations
    def affine_map(self, M: np.ndarray, b: np.ndarray | None = None) -> Zonotope:
        """Image ``{M x + b : x in Z}``.

        Parameters
        ----------
        M : ndarray, shape (p, n)
            Linear part of the map.
        b : ndarray, shape (p,), optional
            Offset; zero when None.

        Returns
        -------
        Zonotope
            The image, in dimension ``p``, with as many generators as Z.
        """
        M = np.asarray(M, dtype=float)
        c = M @ self.center
        if b is not None:
            c = c + _as_vector(b, "b")
        return Zonotope(c, M @ self.generators)

    def __rmatmul__(self, M: np.ndarray) -> Zonotope:
        return self.affine_map(M)

    def translate(self, b: np.ndarray) -> Zonotope:
        """``Z + b``.

        Parameters
        ----------
        b : ndarray, shape (n,)
            Translation.

        Returns
        -------
        Zonotope
            The translated zonotope, same generators.
        """
        return Zonotope(self.center + _as_vector(b, "b"), self.generators)

    def minkowski_sum(self, other: Zonotope | tuple[np.ndarray, np.ndarray]) -> Zonotope:
        """``Z ⊕ other``: centers add, generators concatenate (exact).

        Parameters
        ----------
        other : Zonotope, or tuple (lo, hi) of ndarrays, shape (n,)
            A zonotope, or a box ``(lo, hi)``, which adds ``n`` generators.

        Returns
        -------
        Zonotope
            The sum.
        """
        if isinstance(other, tuple):
            other = Zonotope.box(*other)
        if other.dim != self.dim:
            raise ValueError(f"minkowski_sum: dimensions {self.dim} and {other.dim} differ")
        return Zonotope(self.center + other.center, np.hstack([self.generators, other.generators]))

    def __add__(self, other: object) -> Zonotope:
        if isinstance(other, Zonotope):
            return self.minkowski_sum(other)
        return self.translate(np.asarray(other, dtype=float))

    __radd__ = __add__

    def support(self, d: np.ndarray) -> np.ndarray | float:
        """Support function ``h_Z(d) = d·c + ||Gᵀ d||_1``.

        Parameters
        ----------
        d : ndarray, shape (n,) or (k, n)
            One direction, or ``k`` directions as rows.

        Returns
        -------
        float or ndarray, shape (k,)
        """
        d = np.asarray(d, dtype=float)
        h = d @ self.center + np.abs(d @ self.generators).sum(axis=-1)
        return float(h) if d.ndim == 1 else h

    def interval_hull(self) -> tuple[np.ndarray, np.ndarray]:
        """Tightest enclosing box: ``c ± sum_j |G[:, j]|``; returns ``(lo, hi)``, each shape (n,)."""
        r = np.abs(self.generators).sum(axis=1)
        return self.center - r, self.center + r

    def contains(self, x: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether ``x`` lies in Z, up to ``tol`` in the generator coordinates.

        Solves ``min t  s.t.  G xi = x - c, -t <= xi <= t`` with HiGHS; ``x ∈ Z`` iff ``t <= 1``.
        Minimising the inf-norm (rather than a feasibility LP on ``[-1, 1]^m``) lets the tolerance act
        on a meaningful scale.

        Parameters
        ----------
        x : ndarray, shape (n,)
            The point.
        tol : float, default 1e-9
            Slack on ``t <= 1`` (with no generators: on ``|x - c|``).

        Returns
        -------
        bool
            Whether ``x ∈ Z``.
        """
        x = _as_vector(x, "x")
        m = self.order
        r = x - self.center
        if m == 0:
            return bool(np.all(np.abs(r) <= tol))
        # Variables (xi, t): minimise t.
        cost = np.zeros(m + 1)
        cost[-1] = 1.0
        eye = np.eye(m)
        A_ub = np.block([[eye, -np.ones((m, 1))], [-eye, -np.ones((m, 1))]])
        A_eq = np.hstack([self.generators, np.zeros((self.dim, 1))])
        res = linprog(
            cost,
            A_ub=A_ub,
            b_ub=np.zeros(2 * m),
            A_eq=A_eq,
            b_eq=r,
            bounds=[(None, None)] * m + [(0, None)],
            method="highs",
        )
        return bool(res.status == 0 and res.x[-1] <= 1.0 + tol)

    def reduce_order(self, order: int) -> Zonotope:
        """Over-approximation with at most ``order * n`` generators (Girard's box method).

        Keeps the ``(order - 1) n`` generators that are least box-like (largest ``||g||_1 - ||g||_inf``)
        and replaces the rest by their interval hull, i.e. ``n`` axis-aligned generators. The result
        contains ``Z``.

        Parameters
        ----------
        order : int
            Largest number of generators per dimension, >= 1.

        Returns
        -------
        Zonotope
            Z itself where it has at most ``order * n`` generators, else the over-approximation.
        """
        if order < 1:
            raise ValueError("reduce_order: order must be >= 1")
        n, m = self.dim, self.order
        if m <= order * n:
            return self
        G = self.generators
        score = np.abs(G).sum(axis=0) - np.abs(G).max(axis=0)
        idx = np.argsort(score)[::-1]
        n_keep = (order - 1) * n
        kept, boxed = G[:, idx[:n_keep]], G[:, idx[n_keep:]]
        return Zonotope(self.center, np.hstack([kept, np.diag(np.abs(boxed).sum(axis=1))]))

    def vertices_candidates(self) -> np.ndarray:
        """All ``c + G σ`` for ``σ ∈ {-1, 1}^m``, shape (2^m, n); for tests with small ``m`` only.

        Every vertex of Z is among these points, so the maximum of a linear function over them equals
        the support function: an independent check of :meth:`support`.
        """
        m = self.order
        if m > 16:
            raise ValueError(f"vertices_candidates: 2^{m} points is too many")
        signs = 1.0 - 2.0 * ((np.arange(2**m)[:, None] >> np.arange(m)) & 1)
        return self.center + signs @ self.generators.T


@dataclass(frozen=True)
class ZonotopeHull:
    """Convex hull of the union of zero-centred zonotopes ``{G_s ξ : ||ξ||_inf <= 1}``, s = 1..S.

    The set of a disturbance ``G(ρ) ξ`` whose map depends on the operating point ρ, taken at S samples of
    it (the input-offset errors of the tube designs: ``B ∂T/∂ω̇`` times the acceleration error box). Its
    support function is the largest of the zonotopes', which is all the terminal-set iteration needs; its
    interval hull is the box of every W(i|k).

    Parameters
    ----------
    generators : ndarray, shape (S, n, g)
        The generator matrices ``G_s``.
    """

    generators: np.ndarray

    def __post_init__(self) -> None:
        G = np.asarray(self.generators, dtype=float)
        if G.ndim != 3 or G.shape[0] == 0:
            raise ValueError(f"generators: expected shape (S, n, g) with S >= 1, got {G.shape}")
        object.__setattr__(self, "generators", G)

    @property
    def dim(self) -> int:
        """State dimension ``n``."""
        return int(self.generators.shape[1])

    def support(self, d: np.ndarray) -> np.ndarray | float:
        """Support function ``h(d) = max_s ||G_sᵀ d||_1``.

        Parameters
        ----------
        d : ndarray, shape (n,) or (k, n)
            One direction, or ``k`` directions as rows.

        Returns
        -------
        float or ndarray, shape (k,)
        """
        d = np.asarray(d, dtype=float)
        h = np.abs(np.einsum("...n,sng->s...g", d, self.generators)).sum(axis=-1).max(axis=0)
        return float(h) if d.ndim == 1 else h

    def interval_hull(self) -> np.ndarray:
        """Half-widths (n,) of the tightest enclosing box (the set is symmetric about 0)."""
        return np.abs(self.generators).sum(axis=2).max(axis=0)

    def sample(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Random points of the set, each of a random zonotope: ξ uniform, every other one at ±1.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of the zonotope indices and of ξ.
        count : int
            Number of points.

        Returns
        -------
        ndarray, shape (count, n)
        """
        S, _, g = self.generators.shape
        xi = rng.uniform(-1.0, 1.0, (count, g))
        xi[1::2] = np.sign(xi[1::2])
        return np.einsum("kng,kg->kn", self.generators[rng.integers(0, S, count)], xi)
