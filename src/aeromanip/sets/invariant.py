"""Terminal set: maximal robust positively invariant set, and an on-disk cache.

``maximal_rpi`` runs the Kolmanovsky–Gilbert iteration for ``x+ = A_K x + w``, ``w ∈ W``, with ``A_K`` one
matrix or any matrix in the convex hull of a finite list (the LPV closed loop at the parameter-box
vertices). It is offline work (a Qhull vertex enumeration and a few LPs per iteration, or one LP per
candidate row where Qhull cannot be used), so its result is cached by :func:`cached`.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from aeromanip.sets.polytope import EmptySetError, HPolytope, NotConvergedError
from aeromanip.sets.zonotope import Zonotope, ZonotopeHull

__all__ = ["maximal_rpi", "cached", "cache_key"]

_CACHE_FORMAT = 1  # bump when the stored layout or the algorithm changes, to invalidate old entries


#: A disturbance set as ``maximal_rpi`` takes it: a (hull of) zonotope(s), box half-widths (n,), None
#: (= {0}), or a tuple of these standing for their Minkowski sum.
Disturbance = Zonotope | ZonotopeHull | np.ndarray | None | tuple


def _support_W(W: Disturbance, F: np.ndarray) -> np.ndarray:
    """``h_W`` along the rows of ``F`` (r, n) (for a tuple, the sum of its members': h_{A⊕B} = h_A + h_B)."""
    if W is None:
        return np.zeros(F.shape[0])
    if isinstance(W, tuple):
        return sum((_support_W(part, F) for part in W), np.zeros(F.shape[0]))
    if isinstance(W, (Zonotope, ZonotopeHull)):
        return W.support(F)
    return np.abs(F) @ np.asarray(W, dtype=float)


def maximal_rpi(
    A_K: np.ndarray | Sequence[np.ndarray],
    W: Disturbance,
    X: HPolytope,
    U_K: HPolytope | None = None,
    max_iter: int = 200,
    tol: float = 1e-9,
) -> HPolytope:
    """Maximal RPI set ``O_∞ ⊆ X ∩ U_K`` of ``x+ = A_K x + w`` by the Kolmanovsky–Gilbert iteration.

    ``O_0 = X ∩ U_K``, ``O_{k+1} = O_k ∩ ⋂_v {x : A_v x ∈ O_k ⊖ W}``. Because ``O_k`` is convex, invariance
    under every vertex matrix ``A_v`` implies invariance under their convex hull. Only the rows added in
    the previous iteration need a preimage (the older ones' preimages already hold on ``O_k``), and the
    iteration stops when all new candidate rows are redundant (finite determination), then ``O_k = O_∞``.

    Parameters
    ----------
    A_K : ndarray, shape (n, n) or (V, n, n), or sequence of V arrays (n, n)
        Closed-loop matrix, or the vertex matrices ``A_K(θ_v)`` of a polytopic family.
    W : Zonotope, ZonotopeHull, ndarray of shape (n,) (box half-widths), None, or a tuple of these
        Disturbance set containing 0 (a tuple: the Minkowski sum of its members).
    X : HPolytope
        State constraints (bounded), dimension n.
    U_K : HPolytope, optional
        Input constraints in x, ``{x : F_u K x <= f_u}``.
    max_iter : int
        Iteration budget.
    tol : float
        Redundancy and emptiness tolerance (rows are unit-norm, so it is a distance).

    Returns
    -------
    HPolytope
        ``O_∞`` with unit-norm, non-redundant rows.

    Raises
    ------
    EmptySetError
        If ``X ∩ U_K`` is empty or ``O_k`` becomes empty (W too large for the constraints).
    NotConvergedError
        If the new rows are not all redundant after ``max_iter`` iterations.
    """
    mats = np.asarray(A_K, dtype=float)
    if mats.ndim == 2:
        mats = mats[None]
    n = X.dim
    if mats.shape[1:] != (n, n):
        raise ValueError(f"maximal_rpi: A_K must be ({n}, {n}) matrices, got {mats.shape}")
    O = X if U_K is None else X.intersect(U_K)
    try:
        O = O.remove_redundant(tol)
    except EmptySetError as exc:
        raise EmptySetError(f"maximal_rpi: X ∩ U_K is empty ({exc})") from None
    O_0 = O
    F_new, f_new = O.F, O.f
    for k in range(1, max_iter + 1):
        # Preimage of the newest rows through every vertex matrix, tightened by W.
        f_cand = f_new - _support_W(W, F_new)
        F_cand = np.vstack([F_new @ A for A in mats])
        f_cand = np.tile(f_cand, len(mats))
        try:
            cand = HPolytope(F_cand, f_cand).normalized()
        except EmptySetError as exc:  # a row mapped to 0 by A_K with a negative offset
            raise EmptySetError(f"maximal_rpi: O_{k} is empty ({exc})") from None
        redundant = O.redundant_mask(cand.F, cand.f, tol)
        if np.all(redundant):
            return O
        added = HPolytope(cand.F[~redundant], cand.f[~redundant])
        grown = O.intersect(added)
        _, radius = grown.chebyshev_ball()
        if radius < -tol:
            raise EmptySetError(
                f"maximal_rpi: O_{k} is empty (Chebyshev radius {radius:.3g}); W is too large for X ∩ U_K "
                f"(max h_W over the rows of O_0: {np.max(_support_W(W, O_0.F)):.3g})"
            )
        O = grown.remove_redundant(tol)
        # Rows of `added` that survived the redundancy pass are the ones to propagate next.
        gap = np.abs(O.F[:, None, :] - added.F[None]).max(axis=2) + np.abs(O.f[:, None] - added.f[None])
        is_new = np.any(gap <= 1e-12, axis=1)
        F_new, f_new = O.F[is_new], O.f[is_new]
        if F_new.shape[0] == 0:
            return O
    raise NotConvergedError(
        f"maximal_rpi: not finitely determined within max_iter={max_iter} iterations "
        f"({O.n_rows} rows, {F_new.shape[0]} still new); is A_K Schur for every vertex and W small enough?"
    )


# ---------------------------------------------------------------------------------------------- cache
def _canonical(obj: object) -> object:
    """JSON-ready form with floats rounded to 12 significant digits (stable across platforms)."""
    if isinstance(obj, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, np.ndarray) or (isinstance(obj, (list, tuple)) and _is_numeric_seq(obj)):
        a = np.asarray(obj)
        if a.dtype.kind in "biu":
            return {"shape": list(a.shape), "int": a.reshape(-1).tolist()}
        return {"shape": list(a.shape), "f": [f"{v:.12g}" for v in a.astype(float).reshape(-1)]}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return f"{float(obj):.12g}"
    if obj is None or isinstance(obj, str):
        return obj
    raise TypeError(f"cache key: unsupported type {type(obj).__name__}")


def _is_numeric_seq(seq: Sequence[object]) -> bool:
    try:
        return np.asarray(seq).dtype.kind in "biuf" and len(seq) > 0
    except (ValueError, TypeError):
        return False


def cache_key(key: Mapping[str, object]) -> str:
    """SHA-256 hex digest of the canonical JSON of ``key`` (floats to 12 significant digits).

    Parameters
    ----------
    key : mapping of str to object
        What the cached set depends on: numbers, strings, None, arrays and nested sequences or mappings
        of them.

    Returns
    -------
    str
        64 hexadecimal digits.

    Raises
    ------
    TypeError
        Where a value has a type the canonical form does not cover.
    """
    text = json.dumps(
        {"format": _CACHE_FORMAT, "key": _canonical(key)}, sort_keys=True, separators=(",", ":")
    )
    return hashlib.sha256(text.encode()).hexdigest()


def cached(
    key: Mapping[str, object],
    compute_fn: Callable[[], HPolytope],
    cache_dir: str | os.PathLike,
    prefix: str = "set",
) -> HPolytope:
    """Load the polytope stored under ``key`` from ``cache_dir``, or compute, store and return it.

    The file ``{prefix}-{hash}.npz`` holds ``F``, ``f`` and the canonical key (for inspection). It is
    written to a temporary file in the same folder and moved into place with ``os.replace``, so a reader
    never sees a partial file even with concurrent writers. An unreadable entry is recomputed.

    Parameters
    ----------
    key : mapping
        Everything the result depends on (controller parameters, bounds, gains): numbers, strings,
        arrays, and nested lists/dicts of them.
    compute_fn : callable () -> HPolytope
        Called on a miss.
    cache_dir : path
        Created if missing.
    prefix : str
        File name prefix.
    """
    digest = cache_key(key)
    folder = Path(cache_dir)
    path = folder / f"{prefix}-{digest[:32]}.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                if str(data["digest"]) == digest:
                    return HPolytope(np.array(data["F"]), np.array(data["f"]))
        except (OSError, KeyError, ValueError):
            pass  # corrupt or foreign file: fall through and overwrite it
    P = compute_fn()
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{prefix}-", suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(
                fh,
                F=P.F,
                f=P.f,
                digest=np.array(digest),
                key=np.array(json.dumps(_canonical(key), sort_keys=True)),
            )
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return P
