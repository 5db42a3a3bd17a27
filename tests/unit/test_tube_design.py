"""Offline tube designs of the attitude and arm LPV-MPCs: terminal set, Definition 1 (49), Schur.

The designs are the ones the controllers use, ``attitude_design`` / ``arm_design`` of the ``paper``
configuration on the ``paper`` coupling model (cached on disk under ``$AEROMANIP_CACHE``), the attitude
one with the rotor-lag state (``lpv-mpc``, loop ``attitude_lag``) and without (``lpv-mpc-nolag``, loop
``attitude``). Every check below recomputes its quantity independently of the design code (HiGHS LPs,
sampling, eigenvalues) and compares with a stated tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

from aeromanip import load_config
from aeromanip.controllers.actuators import hover_torque_box
from aeromanip.controllers.arm import ArmParameters, arm_design, symplectic_parameters
from aeromanip.controllers.attitude import (
    AttitudeParameters,
    attitude_design,
    attitude_lag,
    attitude_weights,
    lag_theta,
)
from aeromanip.controllers.envelope import envelope_signals, envelope_state
from aeromanip.controllers.tube import design as tube_module
from aeromanip.modelling import UAMModel
from aeromanip.sets import HPolytope, ZonotopeHull
from aeromanip.types import State

#: Absolute tolerance of set membership and LP bounds (the rows of X_f are unit-norm: a distance).
SET_TOL = 1e-9
#: Relative tolerance of the largest eigenvalue of (49), relative to ||P||_2.
LYAP_RTOL = 1e-9
#: Seeds of the designs' own samples and check samples (the check samples use the seed after it).
_PAPER = load_config("paper").controller
ATTITUDE_DESIGN_SEED, ARM_DESIGN_SEED = _PAPER.attitude.design_seed, _PAPER.arm.design_seed
ATTITUDE_CHECK_SEED, ARM_CHECK_SEED = ATTITUDE_DESIGN_SEED + 1, ARM_DESIGN_SEED + 1
N_FRESH = 1000


# ----------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def cfg():
    return load_config("paper")


@pytest.fixture(scope="module")
def model(cfg):
    return UAMModel(cfg.uam, "paper")


@pytest.fixture(scope="module")
def designs(cfg, model):
    """Both designs with what the tests need beside them: weights, actuator box, parameter sampler."""
    uam, n, env = model.uam, model.n, cfg.controller.tube
    f_hover = uam.m_total * uam.gravity
    att_params = AttitudeParameters(model)
    zero_n, zero3 = np.zeros(n), np.zeros(3)

    def corner(rng: np.random.Generator, bound, size: int) -> np.ndarray:
        """``size`` values at ± ``bound`` (random signs): a corner of the envelope in those signals."""
        return np.where(rng.random(size) < 0.5, -1.0, 1.0) * np.asarray(bound, float)

    def attitude_thetas(seed: int, count: int, corners: bool = False) -> np.ndarray:
        """θ of ``_attitude_design``'s theta_of at ``count`` envelope states drawn as it draws them
        (``corners``: at random corners of the (ω, q, q̇) envelope instead)."""
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(count):
            s = envelope_state(rng, n, env)
            if corners:
                s = s.replace(
                    omega=corner(rng, env.omega, 3), q=corner(rng, env.q, n), dq=corner(rng, env.dq, n)
                )
            parts = att_params.parts(model.reaction(s, zero_n, zero3, f_hover))
            out.append(np.concatenate([parts.P1(s.omega).ravel(), parts.P2.ravel()]))
        return np.array(out)

    arm_params = ArmParameters(model, float(cfg.controller.arm.dt), False)
    lo_f, hi_f = env.f_z[0] * f_hover, env.f_z[1] * f_hover

    def arm_thetas(seed: int, count: int, corners: bool = False) -> np.ndarray:
        """φ of ``_arm_design`` at ``count`` scheduling points (q, q̇, ω, ω̇, f_z) drawn as it draws them
        (``corners``: (q, q̇, ω, ω̇) at random corners of the envelope, f_z at either end)."""
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(count):
            s = State(
                pos=zero3,
                vel=zero3,
                euler=zero3,
                omega=rng.uniform(-env.omega, env.omega, 3),
                q=rng.uniform(-env.q, env.q, n),
                dq=rng.uniform(-env.dq, env.dq, n),
            )
            domega, f_z = rng.uniform(-env.domega, env.domega, 3), float(rng.uniform(lo_f, hi_f))
            if corners:
                s = s.replace(
                    omega=corner(rng, env.omega, 3), q=corner(rng, env.q, n), dq=corner(rng, env.dq, n)
                )
                domega, f_z = corner(rng, env.domega, 3), (lo_f, hi_f)[int(rng.random() < 0.5)]
            out.append(symplectic_parameters(arm_params.lpv(s, domega, f_z).phi))
        return np.array(out)

    def attitude_check_thetas() -> np.ndarray:
        """θ at ``_attitude_design``'s check samples, drawn as it draws them (every other one at a corner)."""
        rng = np.random.default_rng(ATTITUDE_CHECK_SEED)
        states = [envelope_state(rng, n, env, k % 2 == 1) for k in range(env.check_samples)]
        return np.array([att_params.theta(s, zero_n, zero3, f_hover) for s in states])

    def arm_check_thetas() -> np.ndarray:
        """φ at ``_arm_design``'s check samples, drawn as it draws them (``envelope_signals``)."""
        rng = np.random.default_rng(ARM_CHECK_SEED)
        signals = [envelope_signals(rng, n, env, f_hover, k % 2 == 1) for k in range(env.check_samples)]
        return np.array([symplectic_parameters(arm_params.lpv(*sig).phi) for sig in signals])

    ca, cr = cfg.controller.attitude, cfg.controller.arm
    lag = attitude_lag(cfg)
    assert lag is not None, "the paper config models the rotor lag"
    Q_lag, R_lag, _ = attitude_weights(ca, lag)
    return {
        "attitude": {
            "design": attitude_design(cfg, model).tube,
            "Q": np.diag(ca.Q),
            "R": np.diag(ca.R),
            "u_max": hover_torque_box(uam.uav.rotors, f_hover),
            "thetas": attitude_thetas,
            "check_thetas": attitude_check_thetas,
            "seed": ATTITUDE_DESIGN_SEED,
            "fresh_seed": 1,
        },
        "attitude_lag": {
            "design": attitude_design(cfg, model, lag=lag).tube,
            "Q": Q_lag,
            "R": R_lag,
            "u_max": hover_torque_box(uam.uav.rotors, f_hover),
            "thetas": lambda seed, count, corners=False: lag_theta(attitude_thetas(seed, count, corners)),
            "check_thetas": lambda: lag_theta(attitude_check_thetas()),
            "seed": ATTITUDE_DESIGN_SEED,
            "fresh_seed": 1,
        },
        "arm": {
            "design": arm_design(cfg, model).tube,
            "Q": np.diag(cr.Q),
            "R": np.diag(cr.R),
            "u_max": np.asarray(uam.arm.torque_limits, float),
            "thetas": arm_thetas,
            "check_thetas": arm_check_thetas,
            "seed": ARM_DESIGN_SEED,
            "fresh_seed": 2,
        },
        "samples": env.samples,
        "check_samples": env.check_samples,
        "input_fraction": env.input_fraction,
    }


LOOPS = ["attitude", "attitude_lag", "arm"]


# ----------------------------------------------------------------------------------------------- helpers
def _lp_max(c: np.ndarray, P: HPolytope) -> float:
    res = linprog(-c, A_ub=P.F, b_ub=P.f, bounds=(None, None), method="highs")
    assert res.status == 0, f"support LP failed: {res.message}"
    return float(-res.fun)


def hit_and_run(P: HPolytope, count: int, rng: np.random.Generator, steps: int = 60) -> np.ndarray:
    """``count`` points of the bounded polytope ``P``: half interior, half on its boundary.

    ``count`` parallel hit-and-run chains start at the Chebyshev centre and take ``steps`` moves along
    random directions, each to a uniform point of the chord. The last move of the second half goes to a
    chord end instead, which lies on a facet (where an invariance violation would show first).
    """
    centre, radius = P.chebyshev_ball()
    assert centre is not None and radius > 0, "X_f has no interior"
    F, f = P.F, P.f
    x = np.tile(centre, (count, 1))
    for k in range(steps + 1):
        d = rng.standard_normal(x.shape)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        slack = f - x @ F.T  # (count, rows) >= 0
        Fd = d @ F.T
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = slack / Fd
        t_hi = np.where(Fd > 1e-14, ratio, np.inf).min(axis=1)
        t_lo = np.where(Fd < -1e-14, ratio, -np.inf).max(axis=1)
        t = rng.uniform(t_lo, t_hi)
        if k == steps:
            half = count // 2
            t[half:] = np.where(rng.random(count - half) < 0.5, t_lo[half:], t_hi[half:])
        x = x + t[:, None] * d
    return x


def _closed_loops(design, thetas: np.ndarray) -> np.ndarray:
    """A(θ) + B(θ) K: the ancillary (tube, fallback) closed loops."""
    return np.array([a + b @ design.K for a, b in (design.matrices(th) for th in thetas)])


def _terminal_gains(design, thetas: np.ndarray) -> np.ndarray:
    """(S, m, n) the terminal law's gains: K, or the computed-torque K_f(θ) solved here from A(θ) + B(θ) K_f
    = A_cl (numpy least squares; the design's own ``matched_gain`` is not used)."""
    if design.terminal_loop is None:
        return np.broadcast_to(design.K, (len(thetas), *design.K.shape))
    return np.array(
        [np.linalg.lstsq(b, design.terminal_loop - a, rcond=None)[0] for a, b in map(design.matrices, thetas)]
    )


def _lyapunov_eigs(design, thetas: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of A_Kᵀ P A_K − P + Q + Kᵀ R K at each θ (eq. 49: all <= 0), for the ancillary K
    and, with a computed-torque terminal law, for K_f(θ) too (the larger of the two per θ)."""
    P = design.P
    out = np.full(len(thetas), -np.inf)
    laws = [np.broadcast_to(design.K, (len(thetas), *design.K.shape))]
    if design.terminal_loop is not None:
        laws.append(_terminal_gains(design, thetas))
    mats = [design.matrices(th) for th in thetas]
    for gains in laws:
        AKs = np.array([a + b @ k for (a, b), k in zip(mats, gains, strict=True)])
        L = np.einsum("sji,jk,skl->sil", AKs, P, AKs) - P + Q + np.einsum("sji,jk,skl->sil", gains, R, gains)
        out = np.maximum(out, np.linalg.eigvalsh(0.5 * (L + L.transpose(0, 2, 1))).max(axis=1))
    return out


# --------------------------------------------------------------------------------------- 1. terminal set
@pytest.mark.parametrize("loop", LOOPS)
def test_terminal_set_invariance_sampled(designs, loop):
    """A_K x + w ∈ X_f for 10⁴ x ∈ X_f and A_K random convex combinations of ``design.vertices``.

    w: points of the input-offset error set ``design.W_terminal`` (half of them at a vertex of one of its
    zonotopes) when the design's terminal set is robust; otherwise
    (``terminal_robust`` False, ``report['terminal_note']`` gives the numbers) X_f is only the maximal
    *positively* invariant set of the vertex family, so w = 0 is what it guarantees and what is checked.
    Tolerance 1e-9 on the unit-norm rows (the iteration's own redundancy tolerance).
    """
    d = designs[loop]["design"]
    rng = np.random.default_rng(5)
    x = hit_and_run(d.X_f, 10_000, rng)
    assert np.all(d.X_f.contains(x, tol=SET_TOL)), "sampler left X_f"
    weights = rng.dirichlet(np.ones(d.vertices.shape[0]), size=x.shape[0])
    AK = np.einsum("kv,vij->kij", weights, d.vertices)
    x_next = np.einsum("kij,kj->ki", AK, x)
    if d.terminal_robust:
        x_next += d.W_terminal.sample(rng, x.shape[0])
    excess = float((x_next @ d.X_f.F.T - d.X_f.f).max())
    assert excess <= SET_TOL, (
        f"{loop}: A_K x + w leaves X_f by {excess:.3g} (robust={d.terminal_robust}); report {d.report}"
    )


@pytest.mark.parametrize("loop", LOOPS)
def test_terminal_set_invariance_lp(designs, loop):
    """One-step invariance by LP: max_{x∈X_f} F_r A_v x (+ h_W(F_r) if robust) <= f_r + 1e-9 for every
    row r of X_f and every vertex matrix A_v (invariance under their convex hull follows: X_f is convex)."""
    d = designs[loop]["design"]
    F, f = d.X_f.F, d.X_f.f
    h_W = d.W_terminal.support(F) if d.terminal_robust else np.zeros(F.shape[0])
    worst = max(_lp_max(F[r] @ A, d.X_f) + h_W[r] - f[r] for A in d.vertices for r in range(F.shape[0]))
    assert worst <= SET_TOL, f"{loop}: LP invariance margin {worst:.3g} > {SET_TOL}; report {d.report}"


@pytest.mark.parametrize("loop", LOOPS)
def test_terminal_set_within_state_envelope_and_input_share(designs, loop):
    """X_f ⊆ the state envelope box |x| <= x_env (LPs) and |K_f x| <= input_fraction·u_max on X_f for the
    terminal law's gain at every design and check sample (K, or the computed-torque K_f(θ): the maximum
    over the vertices of X_f, Qhull), tolerance 1e-9."""
    entry = designs[loop]
    d, frac = entry["design"], designs["input_fraction"]
    n = d.A0.shape[0]
    x_ext = np.array([[_lp_max(s * e, d.X_f) for e in np.eye(n)] for s in (1.0, -1.0)]).max(axis=0)
    assert np.all(x_ext <= d.x_env + SET_TOL), f"{loop}: X_f reaches {x_ext}, envelope {d.x_env}"
    thetas = np.concatenate([entry["thetas"](entry["seed"], designs["samples"]), entry["check_thetas"]()])
    gains = _terminal_gains(d, thetas)  # (S, m, n)
    m = gains.shape[1]
    rows = np.concatenate([gains, -gains]).reshape(-1, n)  # sample-major, input j at row % m == j
    u_ext = _max_over_vertices(rows, _vertices(d.X_f)).reshape(-1, m).max(axis=0)
    u_f = frac * entry["u_max"]
    assert np.all(u_ext <= u_f + SET_TOL), f"{loop}: |K_f x| on X_f reaches {u_ext}, allowed {u_f}"


@pytest.mark.parametrize("loop", LOOPS)
def test_terminal_set_is_robust(designs, loop):
    """The terminal set is robustly invariant under the input-offset error (``design.terminal_robust``)
    and has an interior (Chebyshev radius > 1e-3: a set of a single point would be robust for W = {0})."""
    d = designs[loop]["design"]
    assert d.terminal_robust, d.report["terminal_note"]
    assert d.X_f.chebyshev_ball()[1] > 1e-3


# ------------------------------------------------------------------------------- 2. Definition 1 and Schur
@pytest.mark.parametrize("loop", LOOPS)
def test_definition1_at_design_samples(designs, loop):
    """(49) at the design's own samples and check samples, regenerated with its seeds and samplers.

    That the regenerated parameters are the design's is checked first: the box of the samples equals
    ``design.theta_lo/theta_hi`` (exactly, same arithmetic). (49): λ_max <= 1e-9·||P||₂ at every sample
    and check sample, and the recomputed worst eigenvalue over both equals ``design.lyapunov_margin`` to
    1e-9·||P||₂; the largest spectral radius over both equals ``design.schur_radius`` to 1e-12.
    """
    entry = designs[loop]
    d = entry["design"]
    thetas = entry["thetas"](entry["seed"], designs["samples"])
    np.testing.assert_array_equal(thetas.min(axis=0), d.theta_lo)
    np.testing.assert_array_equal(thetas.max(axis=0), d.theta_hi)
    assert d.report["check_samples"] == designs["samples"] + designs["check_samples"]
    all_thetas = np.concatenate([thetas, entry["check_thetas"]()])
    AKs = _closed_loops(d, all_thetas)
    eigs = _lyapunov_eigs(d, all_thetas, entry["Q"], entry["R"])
    scale = np.linalg.norm(d.P, 2)
    assert eigs.max() <= LYAP_RTOL * scale, f"{loop}: (49) fails at design samples, worst {eigs.max():.4g}"
    assert abs(eigs.max() - d.lyapunov_margin) <= LYAP_RTOL * scale, (eigs.max(), d.report)
    radius = np.abs(np.linalg.eigvals(AKs)).max()
    assert radius < 1.0, f"{loop}: A_K not Schur on samples ({radius:.4f})"
    assert abs(radius - d.schur_radius) <= 1e-12, (radius, d.schur_radius)


@pytest.mark.parametrize("loop", LOOPS)
def test_schur_at_fresh_samples(designs, loop):
    """A_K(θ) Schur (spectral radius < 1) at 10³ fresh scheduling points of the same envelope."""
    entry = designs[loop]
    AKs = _closed_loops(entry["design"], entry["thetas"](entry["fresh_seed"], N_FRESH))
    radius = float(np.abs(np.linalg.eigvals(AKs)).max())
    assert radius < 1.0, f"{loop}: spectral radius {radius:.4f} at fresh samples"


@pytest.mark.parametrize("loop", LOOPS)
def test_schur_and_definition1_at_envelope_corners(designs, loop):
    """A_K(θ) Schur and (49) (λ_max <= 1e-9·||P||₂) at 500 random corners of the envelope (seed 3).

    Uniform samples seldom come near the corners, where the arm's closed loop is least stable: before
    its design checked corners too, its K reached a spectral radius of 1.03 at q-corners.
    """
    entry = designs[loop]
    d = entry["design"]
    corners = entry["thetas"](3, 500, corners=True)
    radius = float(np.abs(np.linalg.eigvals(_closed_loops(d, corners))).max())
    assert radius < 1.0, f"{loop}: spectral radius {radius:.4f} at envelope corners"
    eigs = _lyapunov_eigs(d, corners, entry["Q"], entry["R"])
    bad = eigs > LYAP_RTOL * np.linalg.norm(d.P, 2)
    assert not bad.any(), f"{loop}: (49) fails at {bad.mean():.1%} of 500 corners, worst {eigs.max():.4g}"


@pytest.mark.parametrize(
    "loop",
    [
        "attitude",  # P 'lyapunov-scaled' with the margin LYAPUNOV_SCALE_MARGIN (1.01 failed here at 1.6 %)
        "attitude_lag",
        "arm",  # the LMI's P, scaled; its check samples (corners of the envelope) are what made it hold
    ],
)
def test_definition1_at_fresh_samples(designs, loop):
    """(49) at 10³ fresh scheduling points of the design's envelope, λ_max <= 1e-9·||P||₂."""
    entry = designs[loop]
    d = entry["design"]
    eigs = _lyapunov_eigs(d, entry["thetas"](entry["fresh_seed"], N_FRESH), entry["Q"], entry["R"])
    bad = eigs > LYAP_RTOL * np.linalg.norm(d.P, 2)
    assert not bad.any(), (
        f"{loop}: (49) fails at {bad.mean():.1%} of {N_FRESH} fresh samples, worst λ_max {eigs.max():.4g}, "
        f"||P|| {np.linalg.norm(d.P, 2):.4g}"
    )


def test_minimal_rpi_share_closed_form():
    """The minimal RPI set of x+ = a x + w, |w| <= w̄, is |x| <= w̄ / (1 − a) (geometric series): its share of
    the box |x| <= 2 is w̄ / (2 (1 − a)), here 0.1 / (2 · 0.2) = 0.25; truncation after 300 terms leaves
    a^300 < 1e-29 of it (tolerance 1e-12)."""
    share = tube_module._minimal_rpi_share(
        np.array([[0.8]]), ZonotopeHull(np.array([[[0.1]]])), HPolytope.box([-2.0], [2.0])
    )
    assert share == pytest.approx(0.25, abs=1e-12)


def _max_over_vertices(M: np.ndarray, V: np.ndarray, block: int = 2000) -> np.ndarray:
    """max_v M v (rows of M, (k,)) over the vertices V (v, n), a block of vertices at a time (memory)."""
    return np.max([(M @ V[i : i + block].T).max(axis=1) for i in range(0, V.shape[0], block)], axis=0)


def _vertices(P: HPolytope) -> np.ndarray:
    """Vertices of the bounded polytope P by Qhull's halfspace intersection around its Chebyshev centre."""
    centre, _ = P.chebyshev_ball()
    return HalfspaceIntersection(np.hstack([P.F, -P.f[:, None]]), centre).intersections


def test_envelope_terminal_set_closed_form():
    """x+ = a x + w, family a ∈ {0.5, 0.6}, |w| <= 0.2, X_f = [−1, 1]: a sample at a = 0.7 is 0.1 from the
    family's hull, so the residual disturbance is 1.1 (margin) · 0.1 · 1 (box of X_f) = 0.11 and, as
    0.6 + 0.2 + 0.11 <= 1, X_f itself is the envelope set; a sample at 0.95 (residual 0.385) leaves
    0.6·|x| <= 1 − 0.585 and then 0.6·|x| <= 0.6917 − 0.585: O_3 is empty. Tolerance 1e-9."""
    family = np.array([[[0.5]], [[0.6]]])
    X_f = HPolytope.box([-1.0], [1.0])
    W = ZonotopeHull(np.array([[[0.2]]]))
    U = HPolytope.box([-10.0], [10.0])
    X_env, box, note = tube_module._envelope_terminal_set(X_f, family, np.array([[[0.7]]]), W, U)
    assert box == pytest.approx([0.11], abs=1e-9) and note == ""
    assert X_env.support(np.array([1.0])) == pytest.approx(1.0, abs=1e-9)
    assert X_env.support(np.array([-1.0])) == pytest.approx(1.0, abs=1e-9)
    X_env, box, note = tube_module._envelope_terminal_set(X_f, family, np.array([[[0.95]]]), W, U)
    assert X_env is None and box == pytest.approx([0.385], abs=1e-9)
    assert "O_3 is empty" in note


def test_grown_envelope_set_closed_form():
    """x+ = a x + w, |w| <= 0.05, X = [−1, 1], family {0.5}, samples a ∈ {0.5, 0.95}: the residual of 0.95
    is 1.1 · 0.45 = 0.495, and 0.5 |x| <= 1 − 0.545, then <= 0.91 − 0.545, <= 0.73 − 0.545, <= 0.37 −
    0.545 < 0 empties O_4; grown to 2 loops (the farthest sample, 0.95, joins) the residuals are 0 and
    0.95 + 0.05 <= 1 keeps all of X. A sample at −0.9 (residual 1.54 > 1 − 0.05) stops the growth at
    once: the family and the set come back unchanged. Tolerance 1e-9."""
    X = HPolytope.box([-1.0], [1.0])
    W = ZonotopeHull(np.array([[[0.05]]]))
    U = HPolytope.box([-10.0], [10.0])
    family = np.array([[[0.5]]])
    X_f, loops, ok, box, note = tube_module._grown_envelope_set(
        X, family, np.array([[[0.5]], [[0.95]]]), W, X, U, sizes=(2,)
    )
    assert ok and note == "" and loops.shape[0] == 2 and loops[1, 0, 0] == 0.95
    assert box == pytest.approx([0.0], abs=1e-9)
    assert X_f.support(np.array([1.0])) == pytest.approx(1.0, abs=1e-9)
    X_f, loops, ok, box, note = tube_module._grown_envelope_set(
        X, family, np.array([[[0.5]], [[-0.9]]]), W, X, U, sizes=(2,)
    )
    assert not ok and loops.shape[0] == 1 and X_f is X
    assert box == pytest.approx([1.54], abs=1e-9)
    assert "1 loops: not invariant" in note and "no larger family is tried" in note


def test_matched_gain_closed_form_and_unreachable_loop():
    """x+ = A x + B u with A = [[1, 0.1], [0, 1]], B = [0, 0.1]ᵀ: A_cl = [[1, 0.1], [−0.5, 0.8]] is reached
    by K_f = [−5, −2] (closed form, 1e-12); A_cl with a changed first row is not (B has no first-row
    entry): TubeDesignError naming the residual."""
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [0.1]])
    K_f = tube_module.matched_gain(A, B, np.array([[1.0, 0.1], [-0.5, 0.8]]))
    np.testing.assert_allclose(K_f, [[-5.0, -2.0]], rtol=0, atol=1e-12)
    with pytest.raises(tube_module.TubeDesignError, match="residual"):
        tube_module.matched_gain(A, B, np.array([[0.9, 0.1], [-0.5, 0.8]]))


def test_hull_residuals_exact_split():
    """A loop inside the family's hull has residual 0 (NNLS finds its weights, to 1e-9); for any other,
    A_K − R is a convex combination of the family: the split is exact (1e-12)."""
    rng = np.random.default_rng(0)
    family = rng.standard_normal((4, 3, 3))
    inside = np.tensordot([0.1, 0.2, 0.3, 0.4], family, axes=1)
    outside = rng.standard_normal((3, 3))
    R = tube_module._hull_residuals(np.array([inside, outside]), family, np.array([1.0, 2.0, 0.5]))
    assert np.abs(R[0]).max() < 1e-9
    lam, *_ = np.linalg.lstsq(family.reshape(4, -1).T, (outside - R[1]).ravel(), rcond=None)
    assert lam.sum() == pytest.approx(1.0, abs=1e-12) and lam.min() >= -1e-12
    assert np.abs(np.tensordot(lam, family, axes=1) - (outside - R[1])).max() < 1e-12


@pytest.mark.parametrize(
    "loop",
    [
        "attitude",  # report['terminal_envelope'] True: invariant at the 4400 design and check samples
        "attitude_lag",  # its family grown to 24 loops (FAMILY_SIZES): invariant at every sample
        "arm",  # computed-torque terminal law: its closed loop is A_cl at every θ
    ],
)
def test_terminal_set_invariance_at_fresh_samples(designs, loop):
    """A_K(θ) X_f ⊕ W ⊆ X_f at 1000 fresh envelope samples θ, not only on the hull of ``design.vertices``:
    max over the vertices of X_f (Qhull) of F_r A_K(θ) v + h_W(F_r) − f_r <= 1e-9 for every row r."""
    d = designs[loop]["design"]
    thetas = designs[loop]["thetas"](designs[loop]["fresh_seed"], N_FRESH)
    gains = _terminal_gains(d, thetas)
    AKs = np.array([a + b @ k for (a, b), k in zip(map(d.matrices, thetas), gains, strict=True)])
    V = _vertices(d.X_f)
    F = d.X_f.F
    slack = d.X_f.f - (d.W_terminal.support(F) if d.terminal_robust else 0.0)
    if d.terminal_loop is None:
        margin = np.array([(F @ A @ V.T).max(axis=1) - slack for A in AKs]).max(axis=1)
    else:
        # Computed torque: every fresh loop is A_cl up to round-off E, and F_r (A_cl + E) v <= F_r A_cl v
        # + ||F_r||_1 max|E| ||v||_1 (the vertices of this X_f are too many for 1000 full products).
        E = float(np.abs(AKs - d.terminal_loop).max())
        assert E <= 1e-12, f"{loop}: a fresh closed loop is {E:.3g} from A_cl"
        reach = E * np.abs(F).sum(axis=1) * np.abs(V).sum(axis=1).max()
        margin = np.array([(_max_over_vertices(F @ d.terminal_loop, V) - slack + reach).max()])
    bad = margin > SET_TOL
    assert not bad.any(), (
        f"{loop}: X_f not invariant at {bad.sum()} of {N_FRESH} fresh samples, worst {margin.max():.3g}"
    )
