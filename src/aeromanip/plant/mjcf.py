"""MJCF of a UAM generated from its parameters (no hand-written XML that could drift from the config).

Layout of the generated model (names are part of the plant's contract with :mod:`aeromanip.plant.plant`):

* body ``uav`` with a free joint ``root``; its inertial frame is the body frame (CoM at the origin,
  principal axes along body x, y, z), mass ``uam.uav.mass``, diagonal inertia ``uam.uav.inertia``;
* bodies ``link1`` .. ``linkN``: link i sits at ``joint_pos`` in its parent body frame (no rotation),
  hinge ``q{i}`` about ``joint_axis`` through the body origin, inertial at ``com`` with diagonal
  ``inertia`` and ``mass``; site ``ee`` at the tip of the last link (payload attachment point);
* site ``origin`` at the UAV origin and sites ``rotor0`` .. at ``RotorParams.positions``;
* cameras (:data:`CAMERAS`): ``chase`` and ``side`` ride with the UAM (MuJoCo's ``trackcom``: they follow the
  centre of mass of the UAV and its arm without turning with it) and frame the UAV with its arm, whatever
  the arm's reach; ``overview`` is fixed in the world;
* actuators, in this order: joint motors ``tau{i}`` (``ctrlrange`` = ±torque_limit), then either
  four body-wrench actuators ``f_z, tau_x, tau_y, tau_z`` on site ``origin`` (``mode="wrench"``) or one
  actuator per rotor (``mode="rotors"``) on site ``rotor{i}`` with gear ``[0, 0, 1, 0, 0, s_i k_m]``: the
  actuator force is the rotor thrust T_i along the site (= body) z axis and it adds the drag torque
  s_i k_m T_i about body z. The motor lag is MuJoCo's first-order filter (``dyntype="filter"``), whose
  activation is the actual thrust, with the time constant matched to RK4 (:func:`rk4_lag_time_constant`)
  so that each physics step is the exact discretisation of the lag.

Only rigid-body physics is left on: contacts and every constraint are disabled, joints have no damping,
armature, friction or limits, geoms are visual only (``contype = conaffinity = 0``) and carry no mass
(``inertiafromgeom="false"``), so the model is exactly the floating-base rigid-body model of the UAM.
``visual=False`` drops the geoms, cameras, light and floor altogether: the plant simulates that model and
renders the full one.
"""

from __future__ import annotations

import math

import numpy as np

from aeromanip.params import UAMParams

__all__ = [
    "build_mjcf",
    "rk4_lag_time_constant",
    "camera_xml",
    "CAMERAS",
    "INTEGRATOR",
    "INTEGRATORS",
    "WRENCH_ACTUATORS",
]

#: Default of :func:`build_mjcf` when no integrator is named: RK4 (4th order, 4 force evaluations per
#: step), the accuracy reference (measured: 2e-12 m after 2 s of manoeuvring at 1 kHz, against 2.4e-3 m
#: for implicitfast). The :class:`~aeromanip.plant.Plant` of a closed-loop run takes ``cfg.sim.integrator``
#: instead (the paper config: implicitfast, 3.5x cheaper per step; docs/plant.md has what it changes).
INTEGRATOR = "RK4"
INTEGRATORS = ("RK4", "implicitfast")

#: The model's cameras: name -> what it shows.
CAMERAS = {
    "chase": "follows the UAM from behind and above, UAV and arm in view",
    "side": "follows the UAM from its side (the arm's plane at zero yaw), UAV and arm in view",
    "overview": "fixed in the world, 4 m from the origin",
}

#: Names of the body-wrench actuators of ``mode="wrench"`` (in body axes, at the body origin).
WRENCH_ACTUATORS = ("f_z", "tau_x", "tau_y", "tau_z")


def rk4_lag_time_constant(tau: float, h: float) -> float:
    """Time constant that makes RK4 reproduce the exact discretisation of a first-order lag.

    MuJoCo's ``filterexact`` dynamics are exact only for the Euler/implicit integrators (under RK4 the
    exponential factor is applied on top of the RK4 average and the lag comes out wrong by ~5 % after
    25 steps). Under RK4, ``dyntype="filter"`` with a constant command gives, per step,
    ``a+ = u + (a - u) P(-h / tau')`` with ``P(x) = 1 + x + x^2/2 + x^3/6 + x^4/24``. Solving
    ``P(-h / tau') = exp(-h / tau)`` for ``tau'`` makes every physics step the exact discretisation
    ``a+ = u + (a - u) exp(-h / tau)`` (to round-off) of the lag with time constant ``tau``.

    Parameters
    ----------
    tau : the motor time constant, s (> 0).
    h : the physics step, s.

    Returns
    -------
    float : the time constant to give MuJoCo, s.
    """
    target = math.exp(-h / tau)
    if target < 0.3:  # P(-x) has its minimum 0.27 near x = 1.6: no solution, and RK4 near its limit
        raise ValueError(
            f"rotor time_constant {tau} s is too short for physics_dt {h} s (need tau >= 0.85 dt)"
        )

    def poly(x: float) -> float:
        return 1.0 - x + x * x / 2.0 - x**3 / 6.0 + x**4 / 24.0

    x = h / tau  # Newton from the exact ratio; P(-x) ~ exp(-x) so a few iterations reach round-off
    for _ in range(50):
        step = (poly(x) - target) / (-1.0 + x - x * x / 2.0 + x**3 / 6.0)
        x -= step
        if abs(step) <= 1e-16 * x:
            break
    return h / x


def _v(x: np.ndarray | list[float] | tuple[float, ...]) -> str:
    """A vector as MJCF text, printed with full double precision (repr) so nothing is rounded."""
    return " ".join(repr(float(c)) for c in x)


def _look_at(eye: np.ndarray, target: np.ndarray) -> str:
    """MJCF ``xyaxes`` of a camera at ``eye`` looking at ``target`` with the world z axis up in the image."""
    back = np.asarray(eye, float) - np.asarray(target, float)
    back /= np.linalg.norm(back)
    x = np.cross([0.0, 0.0, 1.0], back)
    x /= np.linalg.norm(x)
    y = np.cross(back, x)
    return " ".join(f"{c:.6f}" for c in (*x, *y))


def camera_xml(uam: UAMParams, fovy_deg: float = 45.0) -> list[str]:
    """The ``<camera>`` elements of the UAV body (``chase``, ``side``), sized to the UAM.

    Each looks at the middle of the box spanned by the rotors and the stretched-out arm, from far enough
    that a sphere around that box (plus a quarter margin) fits the vertical field of view ``fovy_deg``.

    Parameters
    ----------
    uam : UAMParams
        The aerial manipulator: rotor positions and arm links, m.
    fovy_deg : float, optional
        Vertical field of view of the cameras, degrees.

    Returns
    -------
    list of str
        Two ``<camera>`` elements (``chase``, ``side``), tracking the subtree's centre of mass.
    """
    rot = uam.uav.rotors
    pts = [np.zeros(3), *np.asarray(rot.positions, float)]
    reach = np.zeros(3)
    for lk in uam.arm.links:  # every joint at zero: the arm's own extent (it is at most the sum of lengths)
        reach = reach + np.asarray(lk.joint_pos, float)
        pts.append(reach + np.asarray(lk.tip, float))
    pts = np.array(pts)
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    arm_len = sum(float(np.linalg.norm(lk.tip)) + float(np.linalg.norm(lk.joint_pos)) for lk in uam.arm.links)
    radius = 1.05 * max(float(np.linalg.norm(pts - centre, axis=1).max()), arm_len, rot.arm_length)
    dist = radius / math.tan(math.radians(fovy_deg) / 2.0)
    # Relative to the subtree CoM, which trackcom follows; the CoM sits between the UAV and the arm.
    chase = centre + dist * np.array([-0.66, -0.66, 0.36])
    side = centre + dist * np.array([0.0, -0.97, 0.24])
    return [
        f'<camera name="{name}" mode="trackcom" pos="{_v(eye)}" xyaxes="{_look_at(eye, centre)}" '
        f'fovy="{fovy_deg:g}"/>'
        for name, eye in (("chase", chase), ("side", side))
    ]


def _link_geom(tip: np.ndarray, radius: float, rgba: str) -> str:
    if float(np.linalg.norm(tip)) < 1e-9:
        return f'<geom type="sphere" size="{radius}" rgba="{rgba}"/>'
    return f'<geom type="capsule" fromto="0 0 0 {_v(tip)}" size="{radius}" rgba="{rgba}"/>'


def build_mjcf(
    uam: UAMParams,
    physics_dt: float,
    mode: str = "rotors",
    integrator: str = INTEGRATOR,
    visual: bool = True,
) -> str:
    """MJCF text of the UAM.

    Parameters
    ----------
    uam : the UAM parameters (masses, inertias, arm geometry, rotor layout and limits).
    physics_dt : MuJoCo time step, s.
    mode : ``"rotors"`` (per-rotor thrust actuators with lag and limits) or ``"wrench"`` (the body
        wrench (f_z, tau) applied exactly at the body origin, unlimited, no lag).
    integrator : ``"RK4"`` (default here) or ``"implicitfast"``. The motor lag is the exact discretisation
        under both: ``filter`` with :func:`rk4_lag_time_constant` under RK4, ``filterexact`` otherwise.
    visual : with the geoms, cameras, light and floor (default); False leaves them out: the same bodies,
        joints, sites and actuators, so the same dynamics bit for bit, without MuJoCo placing eighteen
        massless geoms and three cameras at every physics step (the plant's simulation model).

    Returns
    -------
    str : the MJCF document.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator: expected one of {INTEGRATORS}, got {integrator!r}")
    if mode not in ("rotors", "wrench"):
        raise ValueError(f"mode: expected 'rotors' or 'wrench', got {mode!r}")
    rot = uam.uav.rotors
    pos, spins = rot.positions, rot.spins
    n = uam.arm.n
    hub = 0.6 * rot.arm_length * math.sin(math.pi / rot.count) + 0.02  # visual only
    prop_r = 0.9 * rot.arm_length * math.sin(math.pi / rot.count)

    uav_geoms = [f'<geom type="cylinder" size="{hub:.4f} 0.03" rgba="0.2 0.2 0.25 1"/>']
    for i in range(rot.count):
        colour = "0.85 0.3 0.2 0.6" if spins[i] > 0 else "0.2 0.5 0.85 0.6"
        uav_geoms.append(
            f'<geom type="capsule" fromto="0 0 0 {_v(pos[i])}" size="0.012" rgba="0.3 0.3 0.3 1"/>'
        )
        uav_geoms.append(
            f'<geom type="cylinder" pos="{_v(pos[i])}" size="{prop_r:.4f} 0.004" rgba="{colour}"/>'
        )
        uav_geoms.append(f'<site name="rotor{i}" pos="{_v(pos[i])}" size="0.01"/>')

    # The arm: nested bodies, each link body at joint_pos in its parent frame.
    arm_open, arm_close = [], []
    for i, lk in enumerate(uam.arm.links, start=1):
        inner = [
            f'<body name="link{i}" pos="{_v(lk.joint_pos)}">',
            f'<joint name="q{i}" type="hinge" pos="0 0 0" axis="{_v(lk.joint_axis)}"/>',
            f'<inertial pos="{_v(lk.com)}" mass="{lk.mass!r}" diaginertia="{_v(lk.inertia)}"/>',
        ]
        if visual:
            inner.append(_link_geom(lk.tip, 0.012, "0.9 0.75 0.2 1"))
        if i == n:
            inner.append(f'<site name="ee" pos="{_v(lk.tip)}" size="0.015"/>')
        if i == n and visual:
            # Shown (alpha set to 1) once a payload is grasped; visual only, massless like every geom.
            inner.append(
                f'<geom name="payload" type="sphere" pos="{_v(lk.tip)}" size="0.04" rgba="0.2 0.8 0.3 0"/>'
            )
        arm_open.append("\n        ".join(inner))
        arm_close.append("</body>")

    if mode == "wrench":
        gears = ["0 0 1 0 0 0", "0 0 0 1 0 0", "0 0 0 0 1 0", "0 0 0 0 0 1"]
        thrust_act = [
            f'<general name="{name}" site="origin" gear="{g}"/>'
            for name, g in zip(WRENCH_ACTUATORS, gears, strict=True)
        ]
    else:
        dyn = ""
        if rot.time_constant > 0 and integrator == "RK4":
            dyn = f'dyntype="filter" dynprm="{rk4_lag_time_constant(rot.time_constant, physics_dt)!r}"'
        elif rot.time_constant > 0:
            dyn = f'dyntype="filterexact" dynprm="{rot.time_constant!r}"'  # exact under Euler-type steps
        yaw = [float(s * rot.yaw_coefficient) for s in spins]
        thrust_act = [
            f'<general name="rotor{i}" site="rotor{i}" gear="0 0 1 0 0 {yaw[i]!r}" '
            f'{dyn} ctrlrange="{rot.thrust_min!r} {rot.thrust_max!r}"/>'
            for i in range(rot.count)
        ]
    motors = [
        f'<motor name="tau{i}" joint="q{i}" gear="1" ctrlrange="{-lk.torque_limit!r} {lk.torque_limit!r}"/>'
        for i, lk in enumerate(uam.arm.links, start=1)
    ]

    nl = "\n    "
    cameras = camera_xml(uam)
    world = [
        '<light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>',
        '<geom name="floor" type="plane" size="0 0 1" material="grid"/>',
        '<camera name="overview" pos="4 -4 3" xyaxes="0.707 0.707 0 -0.4 0.4 0.825"/>',
    ]
    assets = [
        '<texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.35 0.4 0.45" '
        'width="512"\n             height="512"/>',
        '<material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>',
    ]
    if not visual:
        cameras, world, assets = [], [], []
        uav_geoms = [g for g in uav_geoms if g.startswith("<site")]
    return f"""<mujoco model="uam">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true" boundmass="0" boundinertia="0"
            balanceinertia="false" alignfree="false"/>
  <option timestep="{physics_dt!r}" integrator="{integrator}" gravity="0 0 {-uam.gravity!r}"
          density="0" viscosity="0" wind="0 0 0" magnetic="0 0 0">
    <flag contact="disable" constraint="disable" equality="disable" frictionloss="disable" limit="disable"
          spring="disable" damper="disable" gravity="enable"/>
  </option>
  <visual>
    <global offwidth="1920" offheight="1080"/>
    <quality shadowsize="2048"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <joint damping="0" armature="0" frictionloss="0" stiffness="0" limited="false"/>
  </default>
  <asset>
    {nl.join(assets)}
  </asset>
  <worldbody>
    {nl.join(world)}
    <body name="uav" pos="0 0 0">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="{uam.uav.mass!r}" diaginertia="{_v(uam.uav.inertia)}"/>
      <site name="origin" pos="0 0 0" size="0.01"/>
      {nl.join(cameras)}
      {nl.join(uav_geoms)}
      {nl.join(arm_open)}
      {"".join(arm_close)}
    </body>
  </worldbody>
  <actuator>
    {nl.join(motors + thrust_act)}
  </actuator>
</mujoco>
"""
