"""The recursive Newton-Euler reaction wrench, evaluated once per control step.

Several parts of a cascade (the ERTF attitude loop, the geometric baseline's feedforward, the recorded
reaction estimate) ask the model for the same reaction wrench with the same arguments in one step; the memo
here returns the last result instead of a second evaluation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aeromanip.types import State

__all__ = ["ReactionWrenchMemo"]


class ReactionWrenchMemo:
    """``model.reaction_wrench`` remembering its last call.

    The attitude loop and the cascade's recorded estimate evaluate the same RNE with the very same
    arguments each step (the cascade's state, estimator arrays and thrust); identity of the arguments
    (the memo holds them, so their ids cannot be reused) returns the last result instead of a second
    evaluation. Everything else is forwarded to the model.

    Parameters
    ----------
    model : object
        A :class:`~aeromanip.modelling.UAMModel` (anything with ``reaction_wrench(s, ddq, domega, f_z)``).
    """

    def __init__(self, model: Any):
        self._model = model
        self._args: tuple = ()
        self._out: tuple[np.ndarray, np.ndarray] | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)

    def reaction_wrench(
        self, s: State, ddq: np.ndarray, domega: np.ndarray, f_z: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The model's reaction wrench, the last result where every argument is the last call's.

        ``s``, ``ddq`` and ``domega`` are compared by identity, ``f_z`` by value.

        Parameters
        ----------
        s : State
            The state (joint angles and rates, body rates).
        ddq : numpy.ndarray
            (n_l,) joint accelerations, rad/s².
        domega : numpy.ndarray
            (3,) body angular acceleration, rad/s².
        f_z : float
            Collective thrust, N.

        Returns
        -------
        f_rea : numpy.ndarray
            (3,) reaction force, N, body frame.
        tau_rea : numpy.ndarray
            (3,) reaction torque, N·m, body frame.
        """
        a = self._args
        if a and a[0] is s and a[1] is ddq and a[2] is domega and a[3] == f_z and self._out is not None:
            return self._out
        self._out = self._model.reaction_wrench(s, ddq, domega, f_z)
        self._args = (s, ddq, domega, f_z)
        return self._out
