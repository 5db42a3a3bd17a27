"""Reachable error tubes (35) and support-function constraint tightening (36).

The error ``e = x - x̃`` obeys ``e(i+1) = A_K(i) e(i) + w(i)`` with ``e(0) = 0``, so its reachable sets are
the zonotopes ``R(0) = {0}``, ``R(i+1) = A_K(i) R(i) ⊕ W(i)``. All ``R(i)`` are stored in one zero-padded
array ``G`` of shape ``(N+1, n, M)``: ``G[i]`` holds the generators of ``R(i)`` in its first columns and
zeros after them. Zero generators do not change a support function, so every step's tightening is one
batched matrix product, and the array can be preallocated once and refilled every control step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from aeromanip.sets.zonotope import Zonotope

__all__ = ["tube_size", "reachable_tube", "tighten_box", "tighten_inputs"]

Disturbances = np.ndarray | Sequence[Zonotope] | Sequence[np.ndarray]


def _generator_blocks(W: Disturbances, n: int) -> list[np.ndarray]:
    """Generator matrices (n, m_i) of each W(i); an (N, n) array means boxes with those half-widths."""
    if isinstance(W, np.ndarray) and W.ndim == 2:
        return [np.diag(w) for w in W]
    blocks = []
    for Wi in W:
        if isinstance(Wi, Zonotope):
            if np.any(Wi.center != 0.0):
                # A nonzero mean disturbance belongs in the nominal model, not in the tube.
                raise ValueError("reachable_tube: disturbance zonotopes must be centered at 0")
            blocks.append(Wi.generators)
        else:
            Wi = np.asarray(Wi, dtype=float)
            blocks.append(np.diag(Wi) if Wi.ndim == 1 else Wi)
        if blocks[-1].shape[0] != n:
            raise ValueError(f"reachable_tube: W(i) must have {n} rows, got {blocks[-1].shape[0]}")
    return blocks


def tube_size(W: Disturbances, n: int) -> int:
    """Total generator count ``M = Σ_i m_i``: the last axis of :func:`reachable_tube`'s output.

    Parameters
    ----------
    W : ndarray, shape (N, n), or sequence of N Zonotope / ndarray
        Disturbance sets, as :func:`reachable_tube` takes them.
    n : int
        State dimension.

    Returns
    -------
    int
        ``M``.

    Raises
    ------
    ValueError
        Where a set does not have ``n`` rows or a zonotope is not centered at 0.
    """
    return sum(b.shape[1] for b in _generator_blocks(W, n))


def reachable_tube(
    A_K: np.ndarray | Sequence[np.ndarray], W: Disturbances, out: np.ndarray | None = None
) -> np.ndarray:
    """Generators of ``R(0..N)`` with ``R(0) = {0}``, ``R(i+1) = A_K(i) R(i) ⊕ W(i)`` (eq. 35).

    Parameters
    ----------
    A_K : ndarray, shape (n, n) or (N, n, n), or sequence of N arrays (n, n)
        Closed-loop matrices ``A(θ̃(i)) + B(θ̃(i)) K``; one matrix is used at every step.
    W : ndarray, shape (N, n), or sequence of N Zonotope / ndarray
        Disturbance sets, all centered at 0: rows of half-widths of boxes, zonotopes, half-width
        vectors (n,) or generator matrices (n, m_i).
    out : ndarray, shape (N+1, n, M), optional
        Preallocated output (``M`` from :func:`tube_size`), refilled in place: reuse it every step.

    Returns
    -------
    ndarray, shape (N+1, n, M)
        ``G[i, :, :M_i]`` are the generators of ``R(i)``, ``M_i = Σ_{j<i} m_j``; the rest are zeros.
    """
    A_K = np.asarray(A_K, dtype=float)
    n = A_K.shape[-1]
    boxes = isinstance(W, np.ndarray) and W.ndim == 2
    # Boxes (the online case) skip building per-step diagonal matrices: block i is diag(W[i]).
    blocks = [] if boxes else _generator_blocks(W, n)
    widths = [n] * W.shape[0] if boxes else [b.shape[1] for b in blocks]
    N = len(widths)
    if A_K.ndim not in (2, 3) or (A_K.ndim == 3 and A_K.shape != (N, n, n)):
        raise ValueError(f"reachable_tube: need {N} matrices ({n}, {n}), got {A_K.shape}")
    if boxes and W.shape[1] != n:
        raise ValueError(f"reachable_tube: W must have {n} columns, got {W.shape[1]}")
    offsets = [0]
    for w in widths:
        offsets.append(offsets[-1] + w)
    M = offsets[-1]
    if out is None:
        out = np.zeros((N + 1, n, M))
    elif out.shape != (N + 1, n, M):
        raise ValueError(f"reachable_tube: out must have shape {(N + 1, n, M)}, got {out.shape}")
    else:
        out.fill(0.0)
    # Write every W(i) block first, then propagate: step i maps columns [0, M_i) of R(i) only, which
    # are all nonzero ones, and never overwrites block i of R(i+1).
    if boxes:
        steps, rows = np.divmod(np.arange(N * n), n)
        out[steps + 1, rows, np.arange(N * n)] = W.reshape(-1)
    else:
        for i, blk in enumerate(blocks):
            out[i + 1, :, offsets[i] : offsets[i + 1]] = blk
    for i in range(1, N):
        a = offsets[i]
        A_i = A_K if A_K.ndim == 2 else A_K[i]
        np.matmul(A_i, out[i, :, :a], out=out[i + 1, :, :a])
    return out


def tighten_box(F: np.ndarray, f: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Offsets of ``{F x <= f} ⊖ R`` for zonotopes ``R`` centered at 0: ``f_r - ||Gᵀ F_rᵀ||_1``.

    Parameters
    ----------
    F : ndarray, shape (r, n)
    f : ndarray, shape (r,)
    G : ndarray, shape (n, M) or (N+1, n, M)
        Generators of one set or of a whole tube (output of :func:`reachable_tube`).

    Returns
    -------
    ndarray, shape (r,) or (N+1, r)
        Tightened offsets, all rows and steps at once.
    """
    return f - np.abs(F @ G).sum(axis=-1)


def tighten_inputs(F_u: np.ndarray, f_u: np.ndarray, K: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Offsets of ``U ⊖ K R(i)`` (the input share of (36)); ``K R(i)`` has generators ``K G_i``.

    Parameters
    ----------
    F_u : ndarray, shape (r_u, m_u)
    f_u : ndarray, shape (r_u,)
    K : ndarray, shape (m_u, n)
    G : ndarray, shape (n, M) or (N+1, n, M)

    Returns
    -------
    ndarray, shape (r_u,) or (N+1, r_u)
    """
    # h_{K R}(d) = h_R(Kᵀ d): tighten against R(i) itself along the directions F_u K.
    return tighten_box(F_u @ K, f_u, G)
