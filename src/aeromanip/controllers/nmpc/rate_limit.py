"""The joint-rate bound of the whole-body NMPC, imposed through the dynamics on the command it holds.

Box-FDDP bounds only the controls; a state bound such as ``|q̇| <= dq_max`` can only enter its cost, as a
barrier that lets the rate pass the bound whenever the tracking terms or a rejected step outweigh it. This
module imposes it on the command instead. At the measured state the joint accelerations are affine in the
joint torques (thrusts held):

    q̈(τ) = q̈(τ₀) + B (τ − τ₀),    B = (M⁻¹)_arm,arm  (n, n), positive definite,

so the rate after the command's hold time ``T`` is predicted, to first order in ``T``, as
``q̇ + T q̈(τ)``. Where that prediction leaves ``[-r, r]`` (r = dq_max less a margin), the joint's
acceleration is set to the one that ends the hold on the bound, the others kept, and the torques that
produce it are ``τ₀ + B⁻¹ (q̈_target − q̈(τ₀))``, then clipped to the torque limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.nmpc.model import WholeBodyModel, pin

__all__ = ["RateLimitResult", "JointRateLimit"]

_PRIORITY = 100.0  # weight of a bounded joint's acceleration row over a free joint's


@dataclass(frozen=True)
class RateLimitResult:
    """One application of the rate bound.

    Attributes
    ----------
    tau_arm : numpy.ndarray
        (n,) joint torques to command, N·m.
    active : bool
        Whether the bound changed the torques.
    """

    tau_arm: np.ndarray
    active: bool


class JointRateLimit:
    """The joint-rate bound on the held command (module docstring).

    Parameters
    ----------
    model : WholeBodyModel
        The NMPC's model (its multibody and forward dynamics).
    rate_bound : numpy.ndarray
        (n,) bound r on |q̇| at the end of the hold, rad/s.
    torque_limit : numpy.ndarray
        (n,) joint torque limits, N·m.
    hold : float
        The command's hold time T, s.
    """

    def __init__(self, model: WholeBodyModel, rate_bound: np.ndarray, torque_limit: np.ndarray, hold: float):
        self.model = model
        self.n = model.n_joints
        self.n_rotors = model.n_rotors
        self.rate_bound = np.asarray(rate_bound, dtype=float)
        self.torque_limit = np.asarray(torque_limit, dtype=float)
        self.hold = float(hold)
        self._data = model.pin_model.createData()
        self._nq = 7 + self.n

    def __call__(self, x: np.ndarray, u: np.ndarray) -> RateLimitResult:
        """The joint torques that keep the predicted rates inside the bound.

        Parameters
        ----------
        x : numpy.ndarray
            ((7 + n) + (6 + n),) the measured state in Crocoddyl's layout.
        u : numpy.ndarray
            (N_rotors + n,) the planned command ``[T_1..T_N, tau_arm]``, N and N·m.

        Returns
        -------
        RateLimitResult
            The torques to command and whether they differ from the plan's.
        """
        n, T, r = self.n, self.hold, self.rate_bound
        tau0 = u[self.n_rotors :]
        dq = x[-n:]
        predicted = dq + T * self.model.acceleration(x, u)[6:]
        if np.all(np.abs(predicted) <= r):
            return RateLimitResult(tau_arm=tau0, active=False)
        Minv = pin.computeMinverse(self.model.pin_model, self._data, x[: self._nq])
        B = np.triu(Minv)[6:, 6:]  # Pinocchio fills the upper triangle only
        B = B + np.triu(B, 1).T
        # Joints whose prediction leaves the bound end the hold on it; the others keep their acceleration.
        target = np.clip(predicted, -r, r)
        return RateLimitResult(
            tau_arm=self._torques(B, tau0, (target - predicted) / T, target != predicted), active=True
        )

    def _torques(self, B: np.ndarray, tau0: np.ndarray, dacc: np.ndarray, bound: np.ndarray) -> np.ndarray:
        """Torques within the limits whose acceleration change ``B Δτ`` is closest to ``dacc`` (n,) rad/s²,
        the rows of the joints on their bound (``bound``, (n,) bool) weighted ``_PRIORITY`` times the others.

        An active set over the torque limits: a torque the solution pushes past its limit is fixed there and
        the others are solved again (at most n rounds; with none clipped it is ``B⁻¹ dacc``)."""
        lim = self.torque_limit
        w = np.where(bound, _PRIORITY, 1.0)[:, None]
        fixed = np.zeros(self.n, dtype=bool)
        tau = tau0.copy()
        for _ in range(self.n):
            free = ~fixed
            rhs = dacc - B[:, fixed] @ (tau[fixed] - tau0[fixed])
            step = np.linalg.lstsq(w * B[:, free], w[:, 0] * rhs, rcond=None)[0]
            tau[free] = tau0[free] + step
            over = free & (np.abs(tau) > lim)
            if not over.any():
                break
            tau[over] = np.sign(tau[over]) * lim[over]
            fixed |= over
        return np.clip(tau, -lim, lim)
