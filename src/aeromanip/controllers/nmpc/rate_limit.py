"""The joint-rate bound of the whole-body NMPC, imposed through the dynamics on the command it holds.

Box-FDDP bounds only the controls; a state bound such as ``|q̇| <= dq_max`` can only enter its cost, as a
barrier that lets the rate pass the bound whenever the tracking terms or a rejected step outweigh it. This
module imposes it on the command instead. At the measured state the joint accelerations are affine in the
joint torques (thrusts held):

    q̈(τ) = q̈(τ₀) + B (τ − τ₀),    B = (M⁻¹)_arm,arm  (n, n), positive definite,

The rate at the end of the command's hold time ``T`` is predicted by integrating the model over the hold
(``substeps`` symplectic Euler steps, the command held). Where that prediction leaves ``[-r, r]``
(r = dq_max less a margin), the joint is to end the hold on the bound, the others on their predicted rates,
and the torques are corrected by Newton steps ``Δτ = B⁻¹ (q̇_target − q̇_T(τ)) / T`` (B taken at the
measured state; the rates at the end of the hold are close to affine in τ over one hold), each within the
torque limits, until the bounded joints land within ``tol`` of the bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.nmpc.model import WholeBodyModel, crocoddyl, pin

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
    substeps : int, default 5
        Integration steps of the prediction over the hold.
    newton_steps : int, default 3
        Most torque corrections per call.
    tol : float, default 1e-3
        How close to the bound (rad/s) a corrected rate must land before the corrections stop.
    """

    def __init__(
        self,
        model: WholeBodyModel,
        rate_bound: np.ndarray,
        torque_limit: np.ndarray,
        hold: float,
        *,
        substeps: int = 5,
        newton_steps: int = 3,
        tol: float = 1e-3,
    ):
        self.model = model
        self.n = model.n_joints
        self.n_rotors = model.n_rotors
        self.rate_bound = np.asarray(rate_bound, dtype=float)
        self.torque_limit = np.asarray(torque_limit, dtype=float)
        self.hold = float(hold)
        self._data = model.pin_model.createData()
        self._nq = 7 + self.n
        self.substeps, self.newton_steps, self.tol = int(substeps), int(newton_steps), float(tol)
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(
            model.state, model.actuation, crocoddyl.CostModelSum(model.state, model.nu)
        )
        self._step = crocoddyl.IntegratedActionModelEuler(dam, self.hold / self.substeps)
        self._step_data = self._step.createData()

    def rates_after_hold(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The joint rates at the end of the hold of ``u`` from ``x`` (the model integrated over the hold).

        Parameters
        ----------
        x : numpy.ndarray
            ((7 + n) + (6 + n),) the state in Crocoddyl's layout.
        u : numpy.ndarray
            (N_rotors + n,) the held command ``[T_1..T_N, tau_arm]``, N and N·m.

        Returns
        -------
        numpy.ndarray
            (n,) joint rates, rad/s.
        """
        step, data = self._step, self._step_data
        xk = x
        for _ in range(self.substeps):
            step.calc(data, xk, u)
            xk = data.xnext
        return np.array(xk[-self.n :])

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
        T, r = self.hold, self.rate_bound
        thrusts, tau = u[: self.n_rotors], u[self.n_rotors :]
        predicted = self.rates_after_hold(x, u)
        if np.all(np.abs(predicted) <= r):
            return RateLimitResult(tau_arm=tau, active=False)
        Minv = pin.computeMinverse(self.model.pin_model, self._data, x[: self._nq])
        B = np.triu(Minv)[6:, 6:]  # Pinocchio fills the upper triangle only
        B = B + np.triu(B, 1).T
        # Joints whose prediction leaves the bound end the hold on it; the others keep their end rate.
        target = np.clip(predicted, -r, r)
        bound = target != predicted
        for _ in range(self.newton_steps):
            tau = self._torques(B, tau, (target - predicted) / T, bound)
            predicted = self.rates_after_hold(x, np.concatenate([thrusts, tau]))
            if np.all(np.abs(predicted[bound] - target[bound]) <= self.tol):
                break
        return RateLimitResult(tau_arm=tau, active=True)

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
