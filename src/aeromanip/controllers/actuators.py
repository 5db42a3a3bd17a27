"""Actuator authority of a rotor layout: the body-torque boxes the controllers impose.

A multirotor's body torque and collective thrust come from the same rotors, so how much torque a
controller may ask for depends on the thrust it leaves the rotors. Two boxes are in use:

* :func:`hover_torque_box` — what every rotor can add or remove around an even share of a given
  collective thrust without leaving its thrust range (the tube LPV-MPCs and the ERTF baseline);
* :func:`midrange_torque_box` — what the rotors reach from the middle of their thrust range (the
  ``geometric`` baseline).
"""

from __future__ import annotations

import numpy as np

from aeromanip.params import RotorParams

__all__ = ["hover_torque_box", "midrange_torque_box"]


def hover_torque_box(rotors: RotorParams, thrust: float, fraction: float = 0.8) -> np.ndarray:
    """Body torque the rotor layout can add at collective ``thrust``, per axis.

    Each rotor may move by δ = min(T_share − T_min, T_max − T_share) around the even share T_share =
    thrust / count without changing the collective thrust's feasibility; roll and pitch gain Σ|y_i| δ and
    Σ|x_i| δ, yaw k_m · count · δ.

    Parameters
    ----------
    rotors : the rotor layout and thrust limits.
    thrust : collective thrust, N.
    fraction : share of that torque kept (the rest is headroom for thrust changes within a period).

    Returns
    -------
    numpy.ndarray : (3,) half-widths of the symmetric torque box (roll, pitch, yaw), N·m.
    """
    share = thrust / rotors.count
    delta = max(0.0, min(share - rotors.thrust_min, rotors.thrust_max - share))
    pos = rotors.positions
    return (
        fraction
        * delta
        * np.array([np.abs(pos[:, 1]).sum(), np.abs(pos[:, 0]).sum(), rotors.yaw_coefficient * rotors.count])
    )


def midrange_torque_box(rotors: RotorParams) -> np.ndarray:
    """Body torque reachable with every rotor centred in its thrust range and moved by at most half of it.

    ``½ (T_max − T_min) Σ_i |a_i|`` with a_i = (y_i, −x_i, s_i k_m) the rotor's torque per newton. Larger
    commands are not reachable at a mid-range collective; the allocator saturates what remains.

    Parameters
    ----------
    rotors : the rotor layout and thrust limits.

    Returns
    -------
    numpy.ndarray : (3,) half-widths of the symmetric torque box (roll, pitch, yaw), N·m.
    """
    P = rotors.positions
    per_newton = np.abs(np.column_stack([P[:, 1], -P[:, 0], rotors.spins * rotors.yaw_coefficient]))
    return 0.5 * (rotors.thrust_max - rotors.thrust_min) * per_newton.sum(axis=0)
