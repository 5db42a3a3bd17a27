"""Samples of the operating envelope the tube designs are certified over.

The envelope (``[controller.tube]``) bounds the scheduling signals: body rates ω, joint angles q and rates
q̇, body angular acceleration ω̇ and thrust f_z. Both tube designs draw their parameter samples from it with
these two functions, so the attitude and the arm see the same envelope.
"""

from __future__ import annotations

import numpy as np

from aeromanip.params import TubeDesignParams
from aeromanip.types import State

__all__ = ["envelope_state", "envelope_signals"]


def envelope_state(rng: np.random.Generator, n: int, env: TubeDesignParams, corner: bool = False) -> State:
    """A state with ω, q, q̇ drawn from the design envelope (in that order), the rest zero.

    Parameters
    ----------
    rng : numpy.random.Generator
        The random stream (drawn from in a fixed order, so a seed gives the same samples).
    n : int
        Number of joints.
    env : TubeDesignParams
        The envelope.
    corner : bool, default False
        Each of ω, q, q̇ at ± its bound (random signs), a corner of the envelope; False: uniform.

    Returns
    -------
    State
        The sample (position, velocity and attitude zero).
    """
    z = np.zeros(3)

    def draw(bound: float, size: int) -> np.ndarray:
        return bound * rng.choice((-1.0, 1.0), size) if corner else rng.uniform(-bound, bound, size)

    return State(pos=z, vel=z, euler=z, omega=draw(env.omega, 3), q=draw(env.q, n), dq=draw(env.dq, n))


def envelope_signals(
    rng: np.random.Generator, n: int, env: TubeDesignParams, f_total: float, corner: bool = False
) -> tuple[State, np.ndarray, float]:
    """The arm's scheduling signals drawn from the design envelope.

    Parameters
    ----------
    rng : numpy.random.Generator
        The random stream, as for :func:`envelope_state`.
    n : int
        Number of joints.
    env : TubeDesignParams
        The envelope.
    f_total : float
        m_total g, N; the thrust envelope ``env.f_z`` is in multiples of it.
    corner : bool, default False
        Draw a corner of the envelope, as for :func:`envelope_state`; False: uniform.

    Returns
    -------
    state : State
        A sample of :func:`envelope_state`.
    domega : numpy.ndarray
        (3,) ω̇, rad/s², uniform in ± ``env.domega`` (each at ± the bound with ``corner``).
    f_z : float
        Thrust, N, uniform in the thrust envelope (either end with ``corner``).
    """
    s = envelope_state(rng, n, env, corner)
    lo_f, hi_f = env.f_z[0] * f_total, env.f_z[1] * f_total
    if corner:
        return s, env.domega * rng.choice((-1.0, 1.0), 3), float(rng.choice((lo_f, hi_f)))
    return s, rng.uniform(-env.domega, env.domega, 3), float(rng.uniform(lo_f, hi_f))
