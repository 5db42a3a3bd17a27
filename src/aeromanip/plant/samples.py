"""Raw plant samples: the physics state and the actuation of one instant as one flat row, decoded in bulk.

A closed loop records the true state and the acting wrench at every control period. Reading them field
by field (six state arrays, an :class:`~aeromanip.types.Inputs` of the applied wrench, the rotor thrusts)
costs a dozen small array operations per period; one ``mujoco.mj_getState`` call copies the same numbers
into one row, and :meth:`SampleLayout.decode` splits a whole block of rows afterwards.

Row layout (MuJoCo's state order): ``[qpos (7 + n), qvel (6 + n), act (na), ctrl (n + m)]`` with
``qpos = [pos, quat (w, x, y, z), q]``, ``qvel = [vel, omega, dq]``, ``ctrl = [joint torques, rotor
thrusts (m = N rotors) or the body wrench (m = 4, wrench mode)]`` and ``act`` the lagged rotor thrusts
(rotor mode with a motor time constant; empty otherwise). After a rotor failure the plant scales the
thrust entries of the row by what each rotor still produces, so the row holds the thrusts acting.

The decoded values are the same numbers as :meth:`Plant.state`, :meth:`Plant.rotor_thrusts` and
:meth:`Plant.applied_wrench` give at that instant, bit for bit: positions and rates are copies, and the
wrench ``A @ thrusts`` is evaluated by the same matrix-vector product row by row (NumPy's stacked
``matmul`` runs its vector kernel on each row).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["SAMPLE_STATE", "SampleLayout", "PlantSamples"]

#: The MuJoCo state components of a row, in this order.
SAMPLE_STATE = (
    mujoco.mjtState.mjSTATE_QPOS
    | mujoco.mjtState.mjSTATE_QVEL
    | mujoco.mjtState.mjSTATE_ACT
    | mujoco.mjtState.mjSTATE_CTRL
)


@dataclass(frozen=True)
class PlantSamples:
    """Decoded raw samples, time along the first axis (K rows).

    Attributes
    ----------
    pos : numpy.ndarray
        (K, 3) inertial position, m.
    vel : numpy.ndarray
        (K, 3) inertial velocity, m/s.
    omega : numpy.ndarray
        (K, 3) body rates, rad/s.
    q : numpy.ndarray
        (K, n_l) joint angles, rad.
    dq : numpy.ndarray
        (K, n_l) joint rates, rad/s.
    thrusts : numpy.ndarray
        (K, N_rotors) rotor thrusts acting, N (zeros in wrench mode).
    f_z : numpy.ndarray
        (K,) thrust acting, N.
    tau : numpy.ndarray
        (K, 3) body torque acting, N·m.
    tau_arm : numpy.ndarray
        (K, n_l) joint torques acting (clipped), N·m.
    """

    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    thrusts: np.ndarray
    f_z: np.ndarray
    tau: np.ndarray
    tau_arm: np.ndarray


@dataclass(frozen=True)
class SampleLayout:
    """Where each quantity sits in a raw sample row of one plant.

    Attributes
    ----------
    n_joints : int
        Number of arm joints n_l.
    n_rotors : int
        Number of rotors N.
    nq : int
        MuJoCo's number of generalized positions (7 + n_l).
    nv : int
        MuJoCo's number of generalized velocities (6 + n_l).
    na : int
        MuJoCo's number of activations (the lagged rotor thrusts; 0 without lag or in wrench mode).
    nu : int
        MuJoCo's number of controls (n_l joint torques, then N rotor thrusts or the 4 wrench entries).
    wrench_mode : bool
        Whether the controls after the joint torques are the body wrench (else rotor thrusts).
    allocation : numpy.ndarray
        (4, N) allocation matrix: body wrench [f_z, tau] of the rotor thrusts.
    """

    n_joints: int
    n_rotors: int
    nq: int
    nv: int
    na: int
    nu: int
    wrench_mode: bool
    allocation: np.ndarray

    @property
    def width(self) -> int:
        """Entries per row."""
        return self.nq + self.nv + self.na + self.nu

    @property
    def thrust_slice(self) -> slice:
        """Where the rotor thrusts acting sit (before any failure scaling): the lagged thrusts ``act``
        when the motors lag, else the thrust controls; empty in wrench mode."""
        if self.wrench_mode:
            return slice(0, 0)
        if self.na:
            start = self.nq + self.nv
            return slice(start, start + self.na)
        start = self.nq + self.nv + self.na + self.n_joints
        return slice(start, start + self.n_rotors)

    def decode(self, raw: np.ndarray) -> PlantSamples:
        """Split rows of raw samples into named quantities.

        Parameters
        ----------
        raw : numpy.ndarray
            (K, width) raw sample rows.

        Returns
        -------
        PlantSamples
            The K samples; positions and rates are views of ``raw``, the wrench is computed.
        """
        nq, nv, n = self.nq, self.nv, self.n_joints
        ctrl = self.nq + self.nv + self.na
        thr = ctrl + n
        if self.wrench_mode:
            thrusts = np.zeros((raw.shape[0], self.n_rotors))
            f_z, tau = raw[:, thr], raw[:, thr + 1 : thr + 4]
        else:
            thrusts = raw[:, self.thrust_slice]
            w = np.matmul(self.allocation, thrusts[:, :, None])[:, :, 0]
            f_z, tau = w[:, 0], w[:, 1:4]
        return PlantSamples(
            pos=raw[:, 0:3],
            vel=raw[:, nq : nq + 3],
            omega=raw[:, nq + 3 : nq + 6],
            q=raw[:, 7:nq],
            dq=raw[:, nq + 6 : nq + nv],
            thrusts=thrusts,
            f_z=f_z,
            tau=tau,
            tau_arm=raw[:, ctrl:thr],
        )
