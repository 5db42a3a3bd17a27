"""The MuJoCo plant: a multirotor with an n-link arm, built from the UAM parameters.

MuJoCo's conventions (free-joint layout, actuator order, model fields) stay inside this package; the
outside sees :class:`~aeromanip.types.State`, :class:`~aeromanip.types.Inputs` and :class:`RotorCommand`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from aeromanip import native
from aeromanip.params import Config
from aeromanip.plant.allocation import AllocationReport, Allocator
from aeromanip.plant.disturbances import GustModel, combine_payload
from aeromanip.plant.kernel import PlantKernel, kernel_available
from aeromanip.plant.mjcf import build_mjcf
from aeromanip.plant.options import PayloadOptions, PlantOptions, RotorFailure
from aeromanip.plant.render import OffscreenRenderer
from aeromanip.plant.samples import SAMPLE_STATE, SampleLayout
from aeromanip.plant.sensors import SensorNoise
from aeromanip.plant.state_io import read_accelerations, read_state, read_state_of, write_state
from aeromanip.types import Accelerations, Inputs, State

__all__ = ["Plant", "RotorCommand", "velocity_derivative_is_zero"]


@dataclass(frozen=True)
class RotorCommand:
    """Per-rotor thrust command and joint torques.

    Parameters
    ----------
    thrusts : numpy.ndarray
        (N_rotors,) rotor thrusts, N, clipped to the thrust limits.
    tau_arm : numpy.ndarray
        (n_l,) joint torques, N·m.
    """

    thrusts: np.ndarray
    tau_arm: np.ndarray

    def __post_init__(self) -> None:
        for name in ("thrusts", "tau_arm"):
            a = np.array(getattr(self, name), dtype=float).reshape(-1)
            a.setflags(write=False)
            object.__setattr__(self, name, a)


def velocity_derivative_is_zero(model: mujoco.MjModel) -> bool:
    """Whether the velocity derivative that MuJoCo's ``implicitfast`` adds to the mass matrix is
    identically zero for ``model``: no joint or tendon damping (or the damper disabled), no fluid forces, and
    no actuator force that depends on velocity (fixed or affine gains and biases without a velocity term).

    ``implicitfast`` leaves out the Coriolis and centrifugal terms, so for such a model its step is the
    semi-implicit Euler step.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled model.

    Returns
    -------
    bool
        True when the derivative is zero for every state.
    """
    damper_off = bool(model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_DAMPER)
    damping = model.dof_damping.any() or (model.ntendon > 0 and model.tendon_damping.any())
    fluid = model.opt.density != 0.0 or model.opt.viscosity != 0.0
    fixed, affine = mujoco.mjtGain.mjGAIN_FIXED, mujoco.mjtGain.mjGAIN_AFFINE
    no_bias, affine_bias = mujoco.mjtBias.mjBIAS_NONE, mujoco.mjtBias.mjBIAS_AFFINE
    for i in range(model.nu):
        gain, bias = model.actuator_gaintype[i], model.actuator_biastype[i]
        if not (gain == fixed or (gain == affine and model.actuator_gainprm[i, 2] == 0.0)):
            return False
        if not (bias == no_bias or (bias == affine_bias and model.actuator_biasprm[i, 2] == 0.0)):
            return False
    return (damper_off or not damping) and not fluid


class _EventQueue:
    """Callbacks due at physics-step indices; ``next_step`` is the index of the earliest one."""

    NEVER = 1 << 62

    def __init__(self) -> None:
        self._items: list[tuple[int, int, object]] = []
        self.next_step = self.NEVER

    def clear(self) -> None:
        self._items.clear()
        self.next_step = self.NEVER

    def add(self, step: int, fn: object) -> None:
        self._items.append((step, len(self._items), fn))
        self._items.sort(key=lambda e: (e[0], e[1]))
        self.next_step = self._items[0][0]

    def pop_due(self, step: int) -> list[object]:
        due = [e[2] for e in self._items if e[0] <= step]
        self._items = [e for e in self._items if e[0] > step]
        self.next_step = self._items[0][0] if self._items else self.NEVER
        return due


class Plant:
    """Simulated UAM (MuJoCo, ``cfg.sim.integrator`` unless ``options`` says otherwise, step
    ``cfg.sim.physics_dt``).

    Parameters
    ----------
    cfg : Config
        The configuration (``cfg.uam`` builds the model; ``cfg.sim`` gives the step, mode and noise).
    options : PlantOptions, optional
        Disturbances and initial rotor state (:class:`~aeromanip.plant.options.PlantOptions`); default
        the undisturbed plant.
    mode : {"rotors", "wrench"}, optional
        ``"rotors"`` (allocation, motor lag, thrust limits) or ``"wrench"`` ((f_z, tau) applied exactly at
        the body origin); default ``cfg.sim.mode``.
    compiled : bool, optional
        Run :meth:`step` through the compiled period (:mod:`aeromanip.plant.kernel`) where it can; False:
        the Python path, the reference; default: where a C compiler works and ``AEROMANIP_NATIVE`` is not
        ``0``. :attr:`code_path` says which runs.

    Notes
    -----
    ``model`` and ``data`` are the simulation: the generated model without its visual elements (the same
    dynamics); ``xml`` is the full document, with geoms, cameras and light, which :meth:`render` compiles.
    Under ``"implicitfast"`` the compiled model steps with MuJoCo's Euler integrator when
    :func:`velocity_derivative_is_zero` (the generated model always): the same step, bit for bit.
    Commands are held (zero-order hold) over :meth:`step`. Joint torques are clipped to ±torque_limit in
    both modes. Events (grasp, rotor failure, gust samples) take effect at physics-step boundaries.
    """

    def __init__(
        self,
        cfg: Config,
        options: PlantOptions | None = None,
        mode: str | None = None,
        *,
        compiled: bool | None = None,
    ):
        self.cfg = cfg
        self.options = options if options is not None else PlantOptions()
        self.mode = cfg.sim.mode if mode is None else mode
        self.dt = cfg.sim.physics_dt
        uam = cfg.uam
        self.n_joints = uam.n_joints
        self.integrator = self.options.integrator or cfg.sim.integrator
        self.xml = build_mjcf(uam, self.dt, self.mode, self.integrator)
        # The simulation model leaves out the visual-only elements (same dynamics); render() builds the
        # full model from ``xml`` when first asked for an image.
        self.model = mujoco.MjModel.from_xml_string(
            build_mjcf(uam, self.dt, self.mode, self.integrator, visual=False)
        )
        if self.integrator == "implicitfast" and velocity_derivative_is_zero(self.model):
            # implicitfast solves (M - h D) qacc = f with D the velocity derivative of the smooth forces;
            # with D = 0 that is Euler's M qacc = f: the same step, bit for bit (tested), without building
            # D and factorising M a second time (~11 % of a physics step).
            self.model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
        self.data = mujoco.MjData(self.model)
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._quat, self._nq, self._nv = self._qpos[3:7], self.model.nq, self.model.nv
        self._rotor_mode = self.mode == "rotors"
        self._scratch = mujoco.MjData(self.model)  # for forward_dynamics and mj_setConst
        self._mj_steps = functools.partial(mujoco.mj_step, self.model, self.data)  # (nstep)
        n = self.n_joints
        # Actuators: n joint motors, then 6 rotors or 4 wrench actuators (see mjcf.py).
        self._ctrl_arm = self.data.ctrl[:n]
        self._ctrl_thr = self.data.ctrl[n:]
        self._tau_lim = uam.arm.torque_limits
        self._neg_tau_lim = -self._tau_lim
        self.allocator = Allocator(uam.uav.rotors)
        self.n_rotors = uam.uav.rotors.count
        for f in self.options.rotor_failures:
            if f.rotor >= self.n_rotors:
                raise ValueError(f"rotor_failure.rotor: expected an index < {self.n_rotors}, got {f.rotor}")
        self._uav = self.model.body("uav").id
        self._last_link = self.model.body(f"link{n}").id
        self._tip = np.array(uam.arm.links[-1].tip)
        self._hover = np.array([uam.m_total * uam.gravity, 0.0, 0.0, 0.0])
        self._pristine = {
            name: getattr(self.model, name).copy()
            for name in ("body_mass", "body_ipos", "body_iquat", "body_inertia", "actuator_gear")
        }
        self._payload_shown = False  # the grasped payload's sphere, drawn by render()
        self._thrust_scale = np.ones(self.n_rotors)
        self._scaled = False  # whether a rotor failure scales the thrusts (write_sample's extra work)
        self._model_changed = False
        m = self.model
        self.sample_layout = SampleLayout(
            n_joints=n,
            n_rotors=self.n_rotors,
            nq=m.nq,
            nv=m.nv,
            na=m.na,
            nu=m.nu,
            wrench_mode=self.mode != "rotors",
            allocation=self.allocator.A,
        )
        self._thrust_cols = self.sample_layout.thrust_slice
        self._qv_cols = slice(0, m.nq + m.nv)
        self._kernel: PlantKernel | None = None
        if native.wanted(compiled) and kernel_available():
            self._kernel = PlantKernel(
                m, self.data, self.sample_layout, self.allocator, self._tau_lim, self._thrust_scale
            )
        self.noise = SensorNoise(cfg.sim)
        self._noisy = self.noise.active
        self._gust: GustModel | None = None
        self._gust_every = 0
        if self.options.wind is not None:
            self._gust_every = max(1, round(self.options.wind.update_dt / self.dt))
            self._gust = GustModel(self.options.wind, self._gust_every * self.dt)
        self._events = _EventQueue()
        self._renderer: OffscreenRenderer | None = None
        self._view: tuple[mujoco.MjModel, mujoco.MjData] | None = None  # render()'s full model
        self._k = 0
        self._meas: State | None = None
        self._state: State | None = None  # the true state of the current physics time, read once
        self.last_allocation: AllocationReport | None = None
        self.reset(State.hover(n))

    # ------------------------------------------------------------------------------------------
    # Simulation
    # ------------------------------------------------------------------------------------------
    @property
    def code_path(self) -> str:
        """Which implementation :meth:`step` and :meth:`write_sample` run: ``"compiled"`` or ``"python"``."""
        return "python" if self._kernel is None else "compiled"

    @property
    def time(self) -> float:
        """Simulated time since :meth:`reset`, s (counted in whole physics steps)."""
        return self._k * self.dt

    def reset(self, state: State, seed: int | None = None, thrusts: np.ndarray | None = None) -> State:
        """Restart at ``state`` (time 0) with the undisturbed model and fresh random streams.

        Parameters
        ----------
        state : State
            The initial true state.
        seed : int, optional
            Seeds the sensor noise and the gusts (independent streams); None: fresh OS entropy.
        thrusts : numpy.ndarray, optional
            (N_rotors,) initial actual and commanded rotor thrusts, N (rotor mode); default from
            ``options.initial_thrust`` (``"hover"``: the allocation of f_z = m_total g, tau = 0). In wrench
            mode the initial wrench command is (m_total g, 0) for "hover", 0 for "zero".

        Returns
        -------
        State
            The first measurement.
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        if self._model_changed:  # undo a grasp / rotor failure of the previous run
            for name, value in self._pristine.items():
                getattr(m, name)[:] = value
            mujoco.mj_setConst(m, self._scratch)
            self._model_changed = False
        self._payload_shown = False
        self._thrust_scale[:] = 1.0
        self._scaled = False
        write_state(d.qpos, d.qvel, state)
        hover = self.options.initial_thrust == "hover"
        if self.mode == "rotors":
            if thrusts is None:
                t0 = self.allocator.allocate(self._hover[0], self._hover[1:])[0] if hover else 0.0
            else:
                t0 = np.clip(np.asarray(thrusts, float), self.allocator.t_min, self.allocator.t_max)
            self._ctrl_thr[:] = t0
            if m.na:
                d.act[:] = t0
        else:
            self._ctrl_thr[:] = self._hover if hover else 0.0
        self._ctrl_arm[:] = 0.0
        self.last_allocation = None
        noise_ss, gust_ss = np.random.SeedSequence(seed).spawn(2)
        self._noise_rng = np.random.default_rng(noise_ss)
        self._events.clear()
        self._k = 0
        if self._gust is not None:
            self._gust.reset(np.random.default_rng(gust_ss))
            self._gust.force(d.xfrc_applied[self._uav, 0:3])
            if self._gust.gusty:
                self._events.add(self._gust_every, self._gust_tick)
        opt = self.options
        if opt.payload is not None:
            self._events.add(self._step_of(opt.payload.time), lambda p=opt.payload: self._attach_payload(p))
        for f in opt.rotor_failures:
            self._events.add(self._step_of(f.time), lambda f=f: self._fail_rotor(f))
        self._fire_due()
        mujoco.mj_forward(m, d)
        self._meas = self._state = None
        return self.measure()

    def step(self, command: Inputs | RotorCommand, duration: float | None = None) -> State:
        """Hold ``command`` for ``round(duration / physics_dt)`` physics steps (default: one step).

        Parameters
        ----------
        command : Inputs or RotorCommand
            :class:`Inputs` (f_z, N; tau (3,), N·m; tau_arm (n_l,), N·m), allocated to the rotors in rotor
            mode, applied exactly in wrench mode; or :class:`RotorCommand` (rotor mode only).
        duration : float, optional
            How long to hold it, s; default one physics step.

        Returns
        -------
        State
            The measurement at the end (as :meth:`measure`).
        """
        n = 1 if duration is None else round(duration / self.dt)
        kernel = self._kernel
        if kernel is not None and type(command) is Inputs:  # the compiled calls
            self._check_arm(command.tau_arm)
            if kernel.command(command.f_z, command.tau, command.tau_arm):
                if self._rotor_mode:
                    self.last_allocation = Allocator.EXACT
            else:  # near a thrust limit: the allocation is the reference's own
                self._write_command(command, self._ctrl_thr, self._ctrl_arm)
            self._advance(n, kernel.advance)
            buf = kernel.state.copy()
            buf.setflags(write=False)
            state = self._state = State._over_buffer(buf, self._nq)
        else:
            self._write_command(command, self._ctrl_thr, self._ctrl_arm)
            self._advance(n)
            # measure(), without its two calls: every step is read out (the runner records each state)
            state = self._state = read_state_of(self._qpos, self._qvel, self._quat, self._nq, self._nv)
        self._meas = self.noise.apply(state, self._noise_rng) if self._noisy else state
        return self._meas

    def _advance(self, n: int, stretch: Callable[[int], None] | None = None) -> None:
        """``n`` physics steps in stretches that end at the events (fired after theirs); ``stretch(k)``
        steps k of them, by default MuJoCo's ``mj_step`` through the bindings."""
        stretch = self._mj_steps if stretch is None else stretch
        ev = self._events
        while n > 0:
            k = min(n, ev.next_step - self._k)
            stretch(k)  # the whole stretch in C: no Python work per physics step
            self._k += k
            n -= k
            if self._k >= ev.next_step:
                self._fire_due()
        self._meas = self._state = None

    def _write_command(
        self, command: Inputs | RotorCommand, ctrl_thr: np.ndarray, ctrl_arm: np.ndarray
    ) -> None:
        if isinstance(command, Inputs):
            if self._rotor_mode:
                self.last_allocation = self.allocator.allocate_into(command.f_z, command.tau, ctrl_thr)
            else:
                ctrl_thr[0] = command.f_z
                ctrl_thr[1:4] = command.tau
        elif isinstance(command, RotorCommand):
            if self.mode != "rotors":
                raise ValueError("RotorCommand needs mode='rotors' (this plant runs in wrench mode)")
            np.clip(command.thrusts, self.allocator.t_min, self.allocator.t_max, out=ctrl_thr)
            self.last_allocation = None
        else:
            raise TypeError(f"command: expected Inputs or RotorCommand, got {type(command).__name__}")
        self._check_arm(command.tau_arm)
        # = np.clip(tau_arm, -lim, lim, out=ctrl_arm), without np.clip's ~3 µs of Python dispatch
        np.minimum(np.maximum(command.tau_arm, self._neg_tau_lim, out=ctrl_arm), self._tau_lim, out=ctrl_arm)

    def _check_arm(self, tau_arm: np.ndarray) -> None:
        if tau_arm.shape != self._tau_lim.shape:
            raise ValueError(f"tau_arm: expected {self.n_joints} joint torques, got {tau_arm.shape[0]}")

    # ------------------------------------------------------------------------------------------
    # Read-out
    # ------------------------------------------------------------------------------------------
    def state(self) -> State:
        """The true state now.

        Read from MuJoCo once per physics time (the runner and :meth:`measure` share it; a State is
        immutable); code that writes ``plant.data`` directly must call :meth:`reset` or step afterwards.
        """
        if self._state is None:
            self._state = read_state(self.data.qpos, self.data.qvel)
        return self._state

    def finite(self) -> bool:
        """Whether the physics state (positions and velocities) is finite: the runner's NaN check."""
        # A NaN or an infinity anywhere makes the sum non-finite (inf - inf is NaN).
        return math.isfinite(float(self.data.qpos.sum()) + float(self.data.qvel.sum()))

    def write_sample(self, row: np.ndarray) -> bool:
        """Copy the physics state and the actuation now into ``row`` (layout: :attr:`sample_layout`,
        decoded by :meth:`~aeromanip.plant.samples.SampleLayout.decode`) and say whether it is finite.

        Parameters
        ----------
        row : numpy.ndarray
            (sample_layout.width,) contiguous float64 row, overwritten.

        Returns
        -------
        bool
            Whether positions and velocities are finite (as :meth:`finite`).
        """
        if self._kernel is not None:
            return self._kernel.write_sample(row)
        mujoco.mj_getState(self.model, self.data, row, SAMPLE_STATE)
        if self._scaled:
            row[self._thrust_cols] *= self._thrust_scale
        # A NaN or an infinity anywhere makes the sum non-finite (inf - inf is NaN); a builtin sum of the
        # 19 floats costs less than a NumPy reduction.
        return math.isfinite(sum(row[self._qv_cols].tolist()))

    def measure(self) -> State:
        """The measured state now: the true state plus seeded Gaussian noise (``cfg.sim.noise_*``).

        One noise sample per physics time: repeated calls without stepping return the same measurement.
        """
        if self._meas is None:
            self._meas = self.noise.apply(self.state(), self._noise_rng)
        return self._meas

    def rotor_thrusts(self) -> np.ndarray:
        """(N_rotors,) actual rotor thrusts now (after lag, limits and failures), N; zeros in wrench mode."""
        if self.mode != "rotors":
            return np.zeros(self.n_rotors)
        actual = self.data.act if self.model.na else self._ctrl_thr
        return actual * self._thrust_scale

    def applied_wrench(self) -> Inputs:
        """The actuation acting now: f_z (N) and tau (3,) (N·m) after allocation, lag, limits and failures,
        and the clipped joint torques tau_arm (n_l,), N·m."""
        if self.mode == "rotors":
            w = self.allocator.A @ self.rotor_thrusts()
        else:
            w = self._ctrl_thr
        return Inputs(f_z=w[0], tau=w[1:4], tau_arm=self._ctrl_arm)

    def forward_dynamics(self, state: State, command: Inputs | RotorCommand) -> Accelerations:
        """MuJoCo's accelerations (mj_forward, qacc) at ``state`` under ``command``.

        The simulation is not disturbed. Rotor mode: the rotors are taken at their steady state (actual =
        commanded thrust); wind is not applied; a grasped payload or a rotor failure already in effect is.

        Parameters
        ----------
        state : State
            The state to evaluate at.
        command : Inputs or RotorCommand
            The command, as :meth:`step` takes it.

        Returns
        -------
        Accelerations
            Inertial ζ̈ (m/s²), body ω̇ (rad/s²) and q̈ (rad/s²).
        """
        s = self._scratch
        write_state(s.qpos, s.qvel, state)
        n = self.n_joints
        s.ctrl[:] = 0.0
        s.xfrc_applied[:] = 0.0
        saved = self.last_allocation
        self._write_command(command, s.ctrl[n:], s.ctrl[:n])
        self.last_allocation = saved
        if self.model.na:
            s.act[:] = s.ctrl[n:]
        mujoco.mj_forward(self.model, s)
        return read_accelerations(s.qacc)

    # ------------------------------------------------------------------------------------------
    # Events and disturbances
    # ------------------------------------------------------------------------------------------
    def _step_of(self, t: float) -> int:
        return max(0, math.ceil(t / self.dt - 1e-9))

    def _fire_due(self) -> None:
        for fn in self._events.pop_due(self._k):
            fn()

    def _gust_tick(self) -> None:
        self._gust.advance()
        self._gust.force(self.data.xfrc_applied[self._uav, 0:3])
        self._events.add(self._k + self._gust_every, self._gust_tick)

    def _attach_payload(self, payload: PayloadOptions) -> None:
        m, b = self.model, self._last_link
        mass, com, iquat, inertia = combine_payload(
            float(m.body_mass[b]),
            m.body_ipos[b].copy(),
            m.body_iquat[b].copy(),
            m.body_inertia[b].copy(),
            self._tip,
            payload,
        )
        m.body_mass[b] = mass
        m.body_ipos[b] = com
        m.body_iquat[b] = iquat
        m.body_inertia[b] = inertia
        # Derived constants (subtree masses, ...) follow; the scratch data keeps the live state untouched.
        mujoco.mj_setConst(m, self._scratch)
        self._payload_shown = True
        self._model_changed = True

    def _fail_rotor(self, failure: RotorFailure) -> None:
        if self.mode != "rotors":
            return  # no rotors in wrench mode
        i = failure.rotor
        self._model_changed = True
        self._thrust_scale[i] *= 1.0 - failure.fraction
        self._scaled = True
        self.model.actuator_gear[self.n_joints + i] = (
            self._pristine["actuator_gear"][self.n_joints + i] * (self._thrust_scale[i])
        )

    # ------------------------------------------------------------------------------------------
    # Rendering
    # ------------------------------------------------------------------------------------------
    def render(self, camera: str | int | None = "chase", width: int = 640, height: int = 480) -> np.ndarray:
        """RGB image (height, width, 3), uint8, of the current state.

        Parameters
        ----------
        camera : str, int or None, default "chase"
            ``"chase"`` (follows the UAM), ``"overview"`` (fixed), a camera id, or None (free camera).
        width : int, default 640
            Image width, pixels (at most 1920).
        height : int, default 480
            Image height, pixels (at most 1080).

        Returns
        -------
        numpy.ndarray
            (height, width, 3) uint8 RGB image.

        Raises
        ------
        RenderingUnavailable
            No OpenGL backend; the message says to set ``MUJOCO_GL=egl`` or ``osmesa``.
        """
        if self._view is None:
            view = mujoco.MjModel.from_xml_string(self.xml)
            self._view = (view, mujoco.MjData(view))
        view, vd = self._view
        if self._renderer is None:
            self._renderer = OffscreenRenderer(view)
        # The full model mirrors the simulation: mass properties (a grasp moves the CoM the chase
        # cameras track), the payload's visibility, then the state, placed by the position stage.
        for name in ("body_mass", "body_ipos", "body_iquat", "body_inertia"):
            getattr(view, name)[:] = getattr(self.model, name)
        mujoco.mj_setConst(view, vd)
        view.geom_rgba[view.geom("payload").id, 3] = 1.0 if self._payload_shown else 0.0
        vd.qpos[:], vd.qvel[:], vd.time = self.data.qpos, self.data.qvel, self.data.time
        if self.model.na:
            vd.act[:] = self.data.act
        mujoco.mj_fwdPosition(view, vd)
        return self._renderer.render(vd, camera, width, height)

    def close(self) -> None:
        """Free rendering resources."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
