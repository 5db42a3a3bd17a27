"""Sensor model: the true state plus seeded, independent Gaussian noise (std devs ``SimParams.noise_*``)."""

from __future__ import annotations

import numpy as np

from aeromanip.params import SimParams
from aeromanip.types import State

__all__ = ["SensorNoise"]


class SensorNoise:
    """Additive white Gaussian noise on every state field.

    Parameters
    ----------
    sim : SimParams
        Standard deviations ``noise_pos`` (m), ``noise_vel`` (m/s), ``noise_euler`` (rad),
        ``noise_omega`` (rad/s), ``noise_q`` (rad), ``noise_dq`` (rad/s).
    """

    FIELDS = ("pos", "vel", "euler", "omega", "q", "dq")

    def __init__(self, sim: SimParams):
        self.std = {f: getattr(sim, f"noise_{f}") for f in self.FIELDS}
        self.active = any(s > 0.0 for s in self.std.values())
        self._n_joints = -1  # the layout below is built for the first state seen
        self._std_flat = np.empty(0)

    def _layout(self, n_joints: int) -> None:
        sizes = (3, 3, 3, 3, n_joints, n_joints)
        self._std_flat = np.repeat([self.std[f] for f in self.FIELDS], sizes)
        ends = np.cumsum(sizes).tolist()
        self._slices = [(f, slice(e - n, e)) for f, n, e in zip(self.FIELDS, sizes, ends, strict=True)]
        self._n_joints = n_joints

    def apply(self, state: State, rng: np.random.Generator) -> State:
        """A noisy copy of ``state``; without noise, ``state`` itself (and no draw from ``rng``).

        Parameters
        ----------
        state : State
            The true state.
        rng : numpy.random.Generator
            Source of the noise; one draw per entry of every field, zero-std fields included, in the
            order of :attr:`FIELDS`.

        Returns
        -------
        State
            The measured state.
        """
        if not self.active:
            return state
        n = state.n_joints
        if n != self._n_joints:
            self._layout(n)
        # One draw for all fields: the generator yields the same numbers as one draw per field in turn, and
        # x + std * z is the same elementwise arithmetic on the concatenation.
        z = rng.standard_normal(self._std_flat.shape[0])
        x = np.concatenate([getattr(state, f) for f in self.FIELDS])
        noisy = x + self._std_flat * z
        return State(**{f: noisy[sl] for f, sl in self._slices})
