"""Closed-form disturbance box W(i|k) of eq. (34) for entry-wise LPV models.

The LPV models have ``A(θ) = A0 + Σ_j θ_j A_j`` and ``B(θ) = B0 + Σ_j θ_j B_j`` where every ``A_j`` (or
``B_j``) has a single nonzero entry ``s_j`` at ``(r_j, c_j)``. The model mismatch caused by a parameter
error ``δθ`` is ``w = Σ_j δθ_j (A_j x + B_j u)``, whose ``r``-th component is
``Σ_{j: r_j = r} δθ_j s_j z_{c_j}`` with ``z = x`` or ``u``. With ``|δθ_j| <= i·Δθ̄_j`` after ``i`` steps
and ``z`` in a box, each parameter touches one row only, so the set of reachable ``w`` is exactly a box
with half-widths ``i Σ_{j: r_j = r} Δθ̄_j |s_j| max|z_{c_j}|``: no vertex enumeration (2^18 or 2^27
vertices for the attitude/arm models) is ever needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from aeromanip.sets.zonotope import Zonotope

__all__ = ["EntryMap", "abs_bound", "disturbance_box", "disturbance_zonotope"]

Box = np.ndarray | tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class EntryMap:
    """Where each scheduling parameter enters the LPV matrices.

    Parameter ``j`` adds ``θ_j · scale[j]`` to entry ``(row[j], col[j])`` of ``A`` if
    ``in_B[j]`` is False, or of ``B`` if it is True.

    Parameters
    ----------
    n_x : int
        State dimension.
    n_u : int
        Input dimension.
    in_B : ndarray of bool, shape (p,)
        Which matrix each parameter enters.
    row : ndarray of int, shape (p,)
        Row of each parameter's entry.
    col : ndarray of int, shape (p,)
        Column of each parameter's entry.
    scale : ndarray, shape (p,)
        Coefficient ``s_j`` (e.g. the sampling time ``dt`` for an Euler discretisation).
    """

    n_x: int
    n_u: int
    in_B: np.ndarray
    row: np.ndarray
    col: np.ndarray
    scale: np.ndarray

    def __post_init__(self) -> None:
        in_B = np.asarray(self.in_B, dtype=bool).reshape(-1)
        row = np.asarray(self.row, dtype=int).reshape(-1)
        col = np.asarray(self.col, dtype=int).reshape(-1)
        scale = np.asarray(self.scale, dtype=float).reshape(-1)
        p = in_B.shape[0]
        if not (row.shape == col.shape == scale.shape == (p,)):
            raise ValueError("EntryMap: in_B, row, col and scale must have the same length")
        if np.any(row < 0) or np.any(row >= self.n_x):
            raise ValueError(f"EntryMap: rows must lie in [0, {self.n_x})")
        n_col = np.where(in_B, self.n_u, self.n_x)
        if np.any(col < 0) or np.any(col >= n_col):
            raise ValueError("EntryMap: a column index is out of range for its matrix")
        for name, v in (("in_B", in_B), ("row", row), ("col", col), ("scale", scale)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    @classmethod
    def from_entries(cls, entries: Sequence[tuple[str, int, int, float]], n_x: int, n_u: int) -> EntryMap:
        """Build from a list of entries.

        Parameters
        ----------
        entries : sequence of tuple (str, int, int, float)
            ``[(matrix, row, col, scale), ...]`` with ``matrix`` in ``{"A", "B"}`` (either case), one
            entry per scheduling parameter.
        n_x : int
            State dimension.
        n_u : int
            Input dimension.

        Returns
        -------
        EntryMap
            The map.

        Raises
        ------
        ValueError
            Where a matrix name is neither ``"A"`` nor ``"B"``, or an index is out of range.
        """
        mats = [e[0].upper() for e in entries]
        if any(m not in ("A", "B") for m in mats):
            raise ValueError("EntryMap.from_entries: matrix must be 'A' or 'B'")
        return cls(
            n_x=n_x,
            n_u=n_u,
            in_B=np.array([m == "B" for m in mats], dtype=bool),
            row=np.array([e[1] for e in entries], dtype=int),
            col=np.array([e[2] for e in entries], dtype=int),
            scale=np.array([e[3] for e in entries], dtype=float),
        )

    @property
    def n_params(self) -> int:
        """Number of scheduling parameters ``p``."""
        return int(self.in_B.shape[0])

    def matrices(self, theta: np.ndarray, A0: np.ndarray, B0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``A(θ), B(θ)``: the base matrices with each parameter's term added.

        Parameters
        ----------
        theta : numpy.ndarray
            (p,) scheduling parameters θ.
        A0 : numpy.ndarray
            (n_x, n_x) base state matrix.
        B0 : numpy.ndarray
            (n_x, n_u) base input matrix.

        Returns
        -------
        A : numpy.ndarray
            (n_x, n_x) A(θ), a new array.
        B : numpy.ndarray
            (n_x, n_u) B(θ), a new array.
        """
        theta = np.asarray(theta, dtype=float)
        v = theta * self.scale
        A, B = np.array(A0, dtype=float), np.array(B0, dtype=float)
        a, b = ~self.in_B, self.in_B
        # add.at, because two parameters may share an entry.
        np.add.at(A, (self.row[a], self.col[a]), v[a])
        np.add.at(B, (self.row[b], self.col[b]), v[b])
        return A, B

    def mismatch(self, dtheta: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``w = Σ_j δθ_j (A_j x + B_j u)`` from the definition; vectorised over leading axes.

        Parameters
        ----------
        dtheta : ndarray, shape (..., p)
        x : ndarray, shape (..., n_x)
        u : ndarray, shape (..., n_u)

        Returns
        -------
        ndarray, shape (..., n_x)
        """
        dtheta, x, u = (np.asarray(a, dtype=float) for a in (dtheta, x, u))
        lead = np.broadcast_shapes(dtheta.shape[:-1], x.shape[:-1], u.shape[:-1])
        xu = np.concatenate(
            [np.broadcast_to(x, lead + x.shape[-1:]), np.broadcast_to(u, lead + u.shape[-1:])], axis=-1
        )
        contrib = dtheta * self.scale * xu[..., self.xu_index]
        # Scatter each parameter's contribution into its row (a one-hot matrix keeps it vectorised).
        onehot = np.zeros((self.n_params, self.n_x))
        onehot[np.arange(self.n_params), self.row] = 1.0
        return contrib @ onehot

    @property
    def xu_index(self) -> np.ndarray:
        """Index of the multiplied variable in the stacked vector ``[x; u]``, shape (p,)."""
        return self.col + self.n_x * self.in_B


def abs_bound(box: Box) -> np.ndarray:
    """Componentwise ``max |z|`` over a box.

    Parameters
    ----------
    box : ndarray, shape (d,), or tuple (lo, hi) of ndarrays, shape (d,)
        Symmetric half-widths ``|z| <= box``, or general bounds ``lo <= z <= hi``.

    Returns
    -------
    ndarray, shape (d,)
    """
    if isinstance(box, tuple):
        lo, hi = (np.asarray(b, dtype=float).reshape(-1) for b in box)
        if lo.shape != hi.shape or np.any(lo > hi):
            raise ValueError("abs_bound: need lo <= hi of equal shape")
        return np.maximum(np.abs(lo), np.abs(hi))
    b = np.asarray(box, dtype=float).reshape(-1)
    if np.any(b < 0):
        raise ValueError("abs_bound: half-widths must be >= 0")
    return b


def disturbance_box(
    entry_map: EntryMap, rate_bound: np.ndarray, x_box: Box, u_box: Box, i: int
) -> np.ndarray:
    """Half-widths of the box W(i|k) of eq. (34).

    Parameters
    ----------
    entry_map : EntryMap
        Parameter structure, ``p`` parameters.
    rate_bound : ndarray, shape (p,)
        Per-step rate bounds ``|θ_j(t+1) - θ_j(t)| <= Δθ̄_j``.
    x_box : ndarray, shape (n_x,), or tuple (lo, hi)
        State box (half-widths if symmetric).
    u_box : ndarray, shape (n_u,), or tuple (lo, hi)
        Input box.
    i : int
        Prediction step; the parameter error after ``i`` steps is at most ``i·Δθ̄`` (i = 0 gives {0}).

    Returns
    -------
    ndarray, shape (n_x,)
        ``w̄`` with ``W(i|k) = {w : |w| <= w̄}``, and every corner attained.
    """
    rate = np.asarray(rate_bound, dtype=float).reshape(-1)
    if rate.shape != (entry_map.n_params,) or np.any(rate < 0):
        raise ValueError(f"disturbance_box: rate_bound must be {entry_map.n_params} non-negative values")
    if i < 0:
        raise ValueError("disturbance_box: i must be >= 0")
    xb, ub = abs_bound(x_box), abs_bound(u_box)
    if xb.shape != (entry_map.n_x,) or ub.shape != (entry_map.n_u,):
        raise ValueError(f"disturbance_box: boxes must have {entry_map.n_x} and {entry_map.n_u} entries")
    z = np.concatenate([xb, ub])[entry_map.xu_index]
    w = np.zeros(entry_map.n_x)
    np.add.at(w, entry_map.row, rate * np.abs(entry_map.scale) * z)
    return float(i) * w


def disturbance_zonotope(
    entry_map: EntryMap, rate_bound: np.ndarray, x_box: Box, u_box: Box, i: int
) -> Zonotope:
    """W(i|k) as a zonotope centered at 0 with diagonal generators; see :func:`disturbance_box`.

    Parameters
    ----------
    entry_map : EntryMap
        Parameter structure, ``p`` parameters.
    rate_bound : ndarray, shape (p,)
        Per-step rate bounds ``|θ_j(t+1) - θ_j(t)| <= Δθ̄_j``.
    x_box : ndarray, shape (n_x,), or tuple (lo, hi)
        State box (half-widths if symmetric).
    u_box : ndarray, shape (n_u,), or tuple (lo, hi)
        Input box.
    i : int
        Prediction step (i = 0 gives {0}).

    Returns
    -------
    Zonotope
        Center 0 (n_x,), generators ``diag(w̄)`` (n_x, n_x) with ``w̄`` from :func:`disturbance_box`.
    """
    w = disturbance_box(entry_map, rate_bound, x_box, u_box, i)
    return Zonotope(np.zeros_like(w), np.diag(w))
