"""Attitude and body-rate references from the LMPC force, eqs. (19)-(21) and (2).

The LMPC plans the inertial force ``u* = [u_x, u_y, u_z + m g]`` (N) that thrust and arm reaction must
produce together, eq. (14)::

    u* = R(φ, θ, ψ) F(f_z),    F(f_z) = M_f f_z + f̄ + f_z e3                                     (14)
       = R · [m1f f_z + f̄x,  m2f f_z + f̄y,  (1 + m3f) f_z + f̄z]      (body frame; M_f, f̄ of eq. 11)

Given ψ_r, three unknowns (f_z, φ_r, θ_r) follow in closed form:

* (19) |F(f_z)| = |u*| (rotations keep length): a quadratic in f_z; the largest root is taken
  (the positive one when |f̄| < |u*|, which is the physical case).
* (20) ``v = Rz(ψ)ᵀ u* = Ry(θ) Rx(φ) F``. Ry leaves the y component alone, so
  ``(Rx(φ) F)_y = c_φ F_y - s_φ F_z = v_y = -c`` with ``c = s_ψ u_x - c_ψ u_y``. With a = F_z, b = F_y,
  r = sqrt(a² + b² - c²): ``s_φ = (a c + b r)/(a² + b²)``, ``c_φ = (-b c + a r)/(a² + b²)`` (a
  correction: the paper prints +b c; then a s_φ - b c_φ ≠ c). The + branch of r gives φ → 0 as
  (b, c) → 0 with a > 0 (upright flight); the other root is the flipped attitude.
* (21) the x-z components: ``[[d, -h], [h, d]] [c_θ, s_θ]ᵀ = [e, i]ᵀ`` with d = c_ψ u_x + s_ψ u_y,
  h = u_z + m g, e = F_x, ``i = (Rx(φ) F)_z = F_y s_φ + F_z c_φ`` (the paper prints F_z s_φ), so
  ``θ = atan2(d i - e h, d e + h i)``.

Eq. (14) as printed also multiplies the F_z column of the first two rows by a stray c_φ c_θ; here u = R F is
used directly. ``tests/unit/test_attitude_reference.py`` shows that the printed (14), (20) and (21) each
break ``R(φ_r, θ_r, ψ_r) F(f_z) = u*`` while these formulas satisfy it to 1e-9.

Body-rate reference. The paper tracks body rates ω_r only, which lets the attitude drift (an integral of
rate errors). :class:`AttitudeReference` closes the loop on the angles::

    ω_r = T(η) (η̇_r + K_η (η_r - η))                                                           (2)

with T(η) of eq. (2) at the measured attitude (ω = T(η) η̇ holds at the actual attitude), K_η =
``cfg.controller.attitude_gain`` (1/s), and η̇_r the backward difference of successive references
(the references come from a sampled controller: no analytic derivative exists; a backward difference
is causal and exact for references linear in time between calls). The yaw difference is wrapped to (-π, π].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aeromanip.rotations import euler_rates_to_body, euler_to_matrix

__all__ = [
    "NoThrustSolution",
    "reaction_force",
    "thrust_from_force",
    "angles_from_force",
    "attitude_from_force",
    "AttitudeReferenceResult",
    "AttitudeReference",
    "force_from_attitude",
]


class NoThrustSolution(ValueError):
    """(19)-(21) have no real solution with positive thrust for the given force and reaction terms."""


def reaction_force(f_z: float, M_f: np.ndarray, f_bar: np.ndarray) -> np.ndarray:
    """Body force of thrust plus arm reaction, F(f_z) = M_f f_z + f̄ + f_z e3 (eqs. 11, 14).

    Parameters
    ----------
    f_z : float
        Collective thrust, N.
    M_f : numpy.ndarray
        (3,) reaction-force coefficients on f_z (eq. 11), dimensionless.
    f_bar : numpy.ndarray
        (3,) reaction-force residual f̄ (eq. 11), body frame, N.

    Returns
    -------
    numpy.ndarray
        (3,) F(f_z), body frame, N.
    """
    return np.array([M_f[0] * f_z + f_bar[0], M_f[1] * f_z + f_bar[1], (1.0 + M_f[2]) * f_z + f_bar[2]])


def thrust_from_force(u_star: np.ndarray, M_f: np.ndarray, f_bar: np.ndarray) -> float:
    """Collective thrust f_z from eq. (19): |M_f f_z + f̄ + f_z e3|² = |u*|².

    Parameters
    ----------
    u_star : numpy.ndarray
        (3,) commanded inertial force, N.
    M_f : numpy.ndarray
        (3,) reaction-force coefficients on f_z (eq. 11), dimensionless.
    f_bar : numpy.ndarray
        (3,) reaction-force residual f̄ (eq. 11), body frame, N.

    Returns
    -------
    f_z : float
        The largest real root, N (> 0).

    Raises
    ------
    NoThrustSolution
        No real root, or no positive one.
    """
    m1, m2, m3 = M_f[0], M_f[1], 1.0 + M_f[2]
    fx, fy, fz = f_bar[0], f_bar[1], f_bar[2]
    alpha = m1 * m1 + m2 * m2 + m3 * m3
    beta = m1 * fx + m2 * fy + m3 * fz  # half the linear coefficient
    gamma = fx * fx + fy * fy + fz * fz - (u_star[0] ** 2 + u_star[1] ** 2 + u_star[2] ** 2)
    disc = beta * beta - alpha * gamma
    if alpha <= 0.0 or disc < 0.0:
        raise NoThrustSolution(f"eq. (19) has no real root (discriminant {disc:.3g})")
    sq = math.sqrt(disc)
    # Largest root, in the cancellation-free form when beta > 0.
    f_z = (-beta + sq) / alpha if beta <= 0.0 else -gamma / (beta + sq)
    if not f_z > 0.0:
        raise NoThrustSolution(f"eq. (19) has no positive root (largest root {f_z:.6g} N)")
    return f_z


def angles_from_force(u_star: np.ndarray, psi: float, F: np.ndarray) -> tuple[float, float]:
    """Roll and pitch (φ_r, θ_r) with R(φ_r, θ_r, ψ) F = u*, eqs. (20), (21) corrected (module docstring).

    Parameters
    ----------
    u_star : numpy.ndarray
        (3,) commanded inertial force, N.
    psi : float
        Yaw reference, rad.
    F : numpy.ndarray
        (3,) body force with |F| = |u*| (from :func:`thrust_from_force`), N.

    Returns
    -------
    phi : float
        Roll reference φ_r, rad.
    theta : float
        Pitch reference θ_r, rad.

    Raises
    ------
    NoThrustSolution
        a² + b² < c² (no roll reaches the lateral force; |F_x| exceeds what pitch can tilt).
    """
    cp, sp = math.cos(psi), math.sin(psi)
    ux, uy, uz = u_star[0], u_star[1], u_star[2]
    a, b = F[2], F[1]
    c = sp * ux - cp * uy
    ab = a * a + b * b
    r2 = ab - c * c
    if r2 < 0.0:
        # Round-off can make an exactly reachable force look unreachable by a few ulps.
        if r2 < -1e-12 * max(ab, 1.0):
            raise NoThrustSolution(f"eq. (20): a² + b² - c² = {r2:.3g} < 0")
        r2 = 0.0
    r = math.sqrt(r2)
    phi = math.atan2((a * c + b * r) / ab, (-b * c + a * r) / ab)  # (20), corrected sign of b·c
    d = cp * ux + sp * uy
    e, h = F[0], uz
    i = b * math.sin(phi) + a * math.cos(phi)  # (21), corrected: F_y s_φ + F_z c_φ
    theta = math.atan2(d * i - e * h, d * e + h * i)  # (21)
    return phi, theta


def attitude_from_force(
    u_star: np.ndarray, psi: float, M_f: np.ndarray, f_bar: np.ndarray
) -> tuple[float, float, float]:
    """(f_z, φ_r, θ_r) of eqs. (19)-(21): thrust and attitude with R(φ_r, θ_r, ψ) F(f_z) = u*.

    Parameters
    ----------
    u_star : numpy.ndarray
        (3,) commanded inertial force, N.
    psi : float
        Yaw reference, rad.
    M_f : numpy.ndarray
        (3,) reaction-force coefficients on f_z (eq. 11), dimensionless.
    f_bar : numpy.ndarray
        (3,) reaction-force residual f̄ (eq. 11), body frame, N.

    Returns
    -------
    f_z : float
        Collective thrust, N.
    phi : float
        Roll reference φ_r, rad.
    theta : float
        Pitch reference θ_r, rad.

    Raises
    ------
    NoThrustSolution
        When no such thrust/attitude exists.
    """
    f_z = thrust_from_force(u_star, M_f, f_bar)
    F = reaction_force(f_z, M_f, f_bar)
    phi, theta = angles_from_force(u_star, psi, F)
    return f_z, phi, theta


@dataclass(frozen=True)
class AttitudeReferenceResult:
    """Output of :class:`AttitudeReference`.

    Attributes
    ----------
    f_z : float
        Collective thrust reference, N.
    euler : numpy.ndarray
        (3,) η_r = (φ_r, θ_r, ψ_r), rad.
    euler_rate : numpy.ndarray
        (3,) η̇_r (backward difference), rad/s.
    omega : numpy.ndarray
        (3,) body-rate reference ω_r = T(η)(η̇_r + K_η(η_r - η)), rad/s.
    ok : bool
        False when (19)-(21) had no solution this step; the previous thrust and attitude reference were
        held (or hover, f_z = |u*|, level, on the first step).
    """

    f_z: float
    euler: np.ndarray
    euler_rate: np.ndarray
    omega: np.ndarray
    ok: bool


class AttitudeReference:
    """Thrust, attitude and body-rate references from the LMPC force (eqs. 19-21, 2).

    Call the object once per control step (see :meth:`__call__`); it keeps the previous η_r and its
    time for the backward difference η̇_r (zero on the first call after :meth:`reset`).

    Parameters
    ----------
    gain : float or numpy.ndarray, default 6.0
        K_η of the attitude-error feedback, 1/s (``cfg.controller.attitude_gain``, 10 in the paper
        config; ``controller.geometric.attitude_gain``, 6, for that baseline). A scalar or (3,) per angle.
    feedforward : bool, default True
        Add η̇_r to the feedback, ω_r = T(η)(η̇_r + K_η(η_r - η)); without it ω_r = T(η) K_η (η_r - η).
    """

    def __init__(self, gain: float | np.ndarray = 6.0, feedforward: bool = True):
        self.gain = np.broadcast_to(np.asarray(gain, dtype=float), (3,)).copy()
        self.feedforward = bool(feedforward)
        self._eta = np.zeros(3)
        self._err = np.zeros(3)
        self.reset()

    def reset(self) -> None:
        """Forget the previous reference (the next η̇_r is zero)."""
        self._t_prev: float | None = None
        self._eta_prev = np.zeros(3)
        self._rate = np.zeros(3)
        self._fz_prev: float | None = None
        self.failures = 0

    def __call__(
        self,
        t: float,
        u_star: np.ndarray,
        psi_r: float,
        M_f: np.ndarray,
        f_bar: np.ndarray,
        euler: np.ndarray,
    ) -> AttitudeReferenceResult:
        """References at time t.

        Parameters
        ----------
        t : float
            Time, s.
        u_star : numpy.ndarray
            (3,) LMPC force, N.
        psi_r : float
            Yaw reference, rad.
        M_f : numpy.ndarray
            (3,) reaction-force coefficients of eq. (11), body frame, dimensionless.
        f_bar : numpy.ndarray
            (3,) reaction-force residual of eq. (11), body frame, N.
        euler : numpy.ndarray
            (3,) measured η = (φ, θ, ψ), rad.

        Returns
        -------
        AttitudeReferenceResult
            Thrust, attitude, attitude-rate and body-rate references.
        """
        eta = self._eta
        ok = True
        try:
            f_z, phi, theta = attitude_from_force(u_star, psi_r, M_f, f_bar)
            eta[0], eta[1], eta[2] = phi, theta, psi_r
        except NoThrustSolution:
            ok = False
            self.failures += 1
            if self._fz_prev is None:
                f_z = float(math.sqrt(u_star[0] ** 2 + u_star[1] ** 2 + u_star[2] ** 2))
                eta[0], eta[1], eta[2] = 0.0, 0.0, psi_r
            else:
                f_z = self._fz_prev
                eta[:] = self._eta_prev
                eta[2] = psi_r
        rate = self._rate
        if self._t_prev is not None:
            dt = t - self._t_prev
            if dt > 0.0:  # a repeated call at the same time keeps the last rate
                np.subtract(eta, self._eta_prev, out=rate)
                rate[2] = math.remainder(rate[2], 2.0 * math.pi)
                rate /= dt
        err = self._err
        np.subtract(eta, euler, out=err)
        err[2] = math.remainder(err[2], 2.0 * math.pi)
        err *= self.gain
        if self.feedforward:
            err += rate
        omega = euler_rates_to_body(euler) @ err
        self._t_prev = float(t)
        self._eta_prev[:] = eta
        self._fz_prev = f_z
        return AttitudeReferenceResult(f_z=f_z, euler=eta.copy(), euler_rate=rate.copy(), omega=omega, ok=ok)


def force_from_attitude(euler: np.ndarray, f_z: float, M_f: np.ndarray, f_bar: np.ndarray) -> np.ndarray:
    """u = R(η) F(f_z), eq. (14) computed directly (inverse of :func:`attitude_from_force`).

    Parameters
    ----------
    euler : numpy.ndarray
        (3,) ZYX Euler angles η, rad.
    f_z : float
        Collective thrust, N.
    M_f : numpy.ndarray
        (3,) reaction-force coefficients on f_z (eq. 11), dimensionless.
    f_bar : numpy.ndarray
        (3,) reaction-force residual f̄ (eq. 11), body frame, N.

    Returns
    -------
    numpy.ndarray
        (3,) inertial force u, N.
    """
    return euler_to_matrix(euler) @ reaction_force(f_z, M_f, f_bar)
