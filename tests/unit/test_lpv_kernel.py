"""The compiled per-step LPV evaluations against :mod:`aeromanip.modelling.lpv` (their definition).

Random reaction terms and arm terms (the matrices of the definition, not a model: the arithmetic is what
is checked), both schemes and arms of 1 to 4 joints. The C inverts by Gauss-Jordan elimination, the
reference by the adjugate (3 x 3) or LAPACK: agreement to 1e-12 relative to each array's largest entry.
"""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip import native
from aeromanip.modelling.lpv import arm_lpv, attitude_parts
from aeromanip.modelling.lpv_kernel import ArmLPVKernel, AttitudeHorizon
from aeromanip.modelling.model import ArmTerms, ReactionTerms

pytestmark = pytest.mark.skipif(not native.native_enabled(), reason="no working C compiler")


def _close(a, b):
    return np.abs(a - b).max() <= 1e-12 * max(1.0, np.abs(b).max())


@pytest.mark.parametrize("lag_c", [None, 0.571])
def test_attitude_horizon_equals_the_definition(lag_c):
    """Without the lag: A = I + dt P1, B = dt P2. With it (6 states): those ω rows become
    [I + dt P1, c dt P2] and (1 − c) dt P2, and the rows of the lag state are left as they were."""
    nx = 3 if lag_c is None else 6
    rng = np.random.default_rng(4)
    inertia = np.array([0.18, 0.18, 0.3])
    uMc, uMs = 0.1 * rng.normal(size=(3, 3)), 0.1 * rng.normal(size=(3, 3))
    for N in (1, 4, 7):
        out = {}
        for compiled in (False, True):
            A, B = np.full((N, nx, nx), 7.0), np.full((N, nx, 3), 7.0)
            h = AttitudeHorizon(inertia, uMc, uMs, 0.025, A, B, lag_c=lag_c, compiled=compiled)
            rr = np.random.default_rng(N)
            thetas = []
            for _ in range(10):
                z = 0.02 * rr.normal(size=(4, 3, 3))
                r = ReactionTerms(
                    M_d=z[0],
                    M_c=z[1],
                    M_s=z[2],
                    M_l=z[3],
                    tau_bar=np.zeros(3),
                    M_f=np.zeros(3),
                    f_bar=np.zeros(3),
                )
                omegas = rr.normal(size=(N, 3))
                thetas.append((h(r, omegas), A.copy(), B.copy()))
                if not compiled:  # the definition, step by step
                    parts = attitude_parts(r, inertia, uMc, uMs)
                    c = 0.0 if lag_c is None else lag_c
                    for i in range(N):
                        assert _close(A[i, :3, :3], np.eye(3) + 0.025 * parts.P1(omegas[i]))
                        assert _close(B[i, :3], (1 - c) * 0.025 * parts.P2)
                        if lag_c is not None:
                            assert _close(A[i, :3, 3:], c * 0.025 * parts.P2)
                            assert np.all(A[i, 3:] == 7.0) and np.all(B[i, 3:] == 7.0)
            out[compiled] = thetas
        for (t0, A0, B0), (t1, A1, B1) in zip(out[False], out[True], strict=True):
            assert _close(t1, t0) and _close(A1, A0) and _close(B1, B0)


@pytest.mark.parametrize("scheme", ["euler", "symplectic"])
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_arm_kernel_equals_arm_lpv(n, scheme):
    rng = np.random.default_rng(10 * n)
    k = ArmLPVKernel(n, 0.025, scheme)
    assert k.compiled
    for _ in range(20):
        S = rng.normal(size=(n, n))
        a = ArmTerms(
            M=S @ S.T + 0.05 * np.eye(n),
            C=rng.normal(size=(n, n)),
            G=rng.normal(size=n),
            Q=rng.normal(size=(n, n)),
            T=rng.normal(size=n),
        )
        ref, out = arm_lpv(a, 0.025, scheme), k(a)
        for name in ("A", "B", "phi", "T"):
            assert _close(getattr(out, name), getattr(ref, name)), name


def test_singular_matrices_raise():
    k = ArmLPVKernel(2, 0.025, "symplectic")
    a = ArmTerms(M=np.zeros((2, 2)), C=np.eye(2), G=np.zeros(2), Q=np.eye(2), T=np.zeros(2))
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        k(a)
    A, B = np.zeros((2, 3, 3)), np.zeros((2, 3, 3))
    h = AttitudeHorizon(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), 0.025, A, B)
    z = np.zeros((3, 3))
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        h(
            ReactionTerms(
                M_d=z, M_c=z, M_s=z, M_l=z, tau_bar=np.zeros(3), M_f=np.zeros(3), f_bar=np.zeros(3)
            ),
            np.zeros((2, 3)),
        )
