"""The joint-rate bound of the whole-body NMPC, imposed through the dynamics on the command it holds.

Box-FDDP bounds only the controls; a state bound such as ``|q̇| <= dq_max`` can only enter its cost, as a
barrier that lets the rate pass the bound whenever the tracking terms or a rejected step outweigh it. This
module imposes it on the command instead.

The joint rates at the end of the command's hold time ``T`` are predicted by integrating the model over the
hold (``substeps`` symplectic Euler steps of Crocoddyl's action model, the command held), with their
Jacobian ``J = ∂q̇_T/∂τ`` (n, n) chained through the steps' derivatives. Where the prediction leaves
``[-r, r]`` (r = dq_max less a margin), those joints are to end the hold on the bound and the others on
their predicted rates; Gauss-Newton steps ``J Δτ = q̇_target − q̇_T(τ)`` (the bounded joints' rows weighted
100 times the others', torques that pass their limits fixed there), each halved until it lowers the
weighted miss, correct the torques until the bounded joints land within ``tol`` of the bound. Over one
hold of this light arm the rates are far from affine in τ (the torques move the configuration), so the
Jacobian is re-evaluated at each step; where the steps stall outside the bound, the torques are shrunk
towards zero (factors 1/2, 1/4, 0) and the first that keeps every rate inside, else the one of least excess,
is commanded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aeromanip.controllers.nmpc.model import WholeBodyModel, crocoddyl

__all__ = ["RateLimitResult", "JointRateLimit"]

_PRIORITY = 100.0  # weight of a bounded joint's row over a free joint's
_HALVINGS = 4  # most halvings of one Gauss-Newton step
_SHRINK = (0.5, 0.25, 0.0)  # factors on the torques tried where the Gauss-Newton steps stall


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
        Most Gauss-Newton corrections of the torques per call.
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
            xk = data.xnext.copy()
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
        r = self.rate_bound
        thrusts, tau = u[: self.n_rotors], u[self.n_rotors :]
        predicted = self.rates_after_hold(x, u)
        if np.all(np.abs(predicted) <= r):
            return RateLimitResult(tau_arm=tau, active=False)
        # Joints whose prediction leaves the bound end the hold on it; the others keep their end rate.
        target = np.clip(predicted, -r, r)
        bound = target != predicted
        w = np.where(bound, _PRIORITY, 1.0)
        miss = float(np.sum((w * (target - predicted)) ** 2))
        for _ in range(self.newton_steps):
            J = self._jacobian(x, np.concatenate([thrusts, tau]))
            step = self._gauss_newton(J, tau, target - predicted, w) - tau
            for _ in range(_HALVINGS + 1):
                trial = tau + step
                rates = self.rates_after_hold(x, np.concatenate([thrusts, trial]))
                trial_miss = float(np.sum((w * (target - rates)) ** 2))
                if trial_miss < miss:
                    break
                step = 0.5 * step
            else:
                break  # no step lowers the miss: keep the best torques so far
            tau, predicted, miss = trial, rates, trial_miss
            if np.all(np.abs(predicted[bound] - target[bound]) <= self.tol):
                break
        # Where the corrections stall short of the bound (the rates are that nonlinear in τ), the torques are
        # shrunk towards zero, the first that keeps every rate inside taken, else the least excess seen.
        best, best_excess = tau, float(np.max(np.abs(predicted) - r))
        for scale in _SHRINK:
            if best_excess <= self.tol:
                break
            trial = scale * tau
            excess = float(np.max(np.abs(self.rates_after_hold(x, np.concatenate([thrusts, trial]))) - r))
            if excess < best_excess:
                best, best_excess = trial, excess
        return RateLimitResult(tau_arm=best, active=True)

    def _jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``∂q̇_T/∂τ`` (n, n) of the end-of-hold joint rates, chained through the integration steps."""
        step, data = self._step, self._step_data
        S = np.zeros((x.size - 1, u.size))  # tangent-space sensitivity of the state to u
        xk = x
        for _ in range(self.substeps):
            step.calc(data, xk, u)
            step.calcDiff(data, xk, u)
            S = data.Fx @ S + data.Fu
            xk = data.xnext.copy()
        return S[-self.n :, self.n_rotors :]

    def _gauss_newton(self, J: np.ndarray, tau0: np.ndarray, miss: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Torques within the limits whose rate change ``J Δτ`` is closest to ``miss`` (n,) rad/s in the
        norm weighted by ``w`` (n,).

        An active set over the torque limits: a torque the solution pushes past its limit is fixed there and
        the others are solved again (at most n rounds; with none clipped it is ``J⁻¹ miss``)."""
        lim = self.torque_limit
        fixed = np.zeros(self.n, dtype=bool)
        tau = tau0.copy()
        for _ in range(self.n):
            free = ~fixed
            rhs = miss - J[:, fixed] @ (tau[fixed] - tau0[fixed])
            delta = np.linalg.lstsq(w[:, None] * J[:, free], w * rhs, rcond=None)[0]
            tau[free] = tau0[free] + delta
            over = free & (np.abs(tau) > lim)
            if not over.any():
                break
            tau[over] = np.sign(tau[over]) * lim[over]
            fixed |= over
        return np.clip(tau, -lim, lim)
