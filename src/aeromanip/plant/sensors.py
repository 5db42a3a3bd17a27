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

    def apply(self, state: State, rng: np.random.Generator) -> State:
        """A noisy copy of ``state``; without noise, ``state`` itself (and no draw from ``rng``).

        Parameters
        ----------
        state : State
            The true state.
        rng : numpy.random.Generator
            Source of the noise; one draw per entry of every field, zero-std fields included.

        Returns
        -------
        State
            The measured state.
        """
        if not self.active:
            return state
        # Draw every field (even zero-std ones) so the stream does not depend on which stds are zero.
        noisy = {}
        for f in self.FIELDS:
            x = getattr(state, f)
            noisy[f] = x + self.std[f] * rng.standard_normal(x.shape[0])
        return State(**noisy)
