"""Benchmark of the MuJoCo plant (paper config: hexarotor, 3-link arm, 1 kHz physics).

Prints JSON:
  physics_step_us            one 1 kHz physics step under RK4 in rotor mode (6 rotors with motor lag, 3
                             joint motors), stepped inside MuJoCo (how Plant.step runs a control period)
  physics_step_wrench_us     the same in wrench mode (no rotors, no lag)
  physics_step_implicitfast_us  rotor mode with PlantOptions(integrator="implicitfast") (which the plant
                             steps as Euler, the same step)
  control_period_us          one 25-step (40 Hz) control period: command write (allocation), 25 physics
                             steps, measurement read (State), as a closed loop calls it (the config's
                             integrator, ``integrator``; the plant's default path)
  control_period_per_step_us control_period_us / 25
  period_paths               the plant's two paths, Plant(compiled=True) and (compiled=False), alternated:
                             {compiled, python} each with period_us (Plant.step over 25 physics steps),
                             overhead_us (Plant.step without a physics step: command and read-out alone)
                             and write_sample_us; only ``python`` without a compiler
  path_agreement             where the compiled plant's numbers are the Python path's bit for bit:
                             ``allocation`` {commands, compiled (those the kernel allocated itself, not
                             within 1e-9 N of a limit), identical (of those, controls equal bit for bit),
                             max_abs_diff_N}, and ``closed_loop`` {scenario: {controller: {identical,
                             max_abs_diff}}} over every recorded signal but ``time.*`` of a 40 s run;
                             null without a compiler
  python_step_1ms_us         Plant.step(command, 1 ms) called once per physics step (Python per step)
  simulation_model           one implicitfast physics step of the model as written (geoms, cameras, light,
                             MuJoCo's implicitfast) against the plant's simulation model (no visual
                             elements, stepped as Euler, the same step bit for bit), each variant alone:
                             {full_implicitfast_us, full_euler_us, bare_implicitfast_us, plant_us,
                             plant_over_full}, medians of 200 interleaved bursts of 100 steps
Each other figure is the median of ``--repeats`` repeats.
Usage: python benchmarks/bench_plant.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import mujoco
import numpy as np

from aeromanip import Inputs, State, load_config
from aeromanip.plant import Plant, PlantOptions


def _median_us(fn, n_inner: int, repeats: int, per: int = 1) -> float:
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n_inner)
        samples.append((time.perf_counter() - t0) / (n_inner * per) * 1e6)
    return statistics.median(samples)


def _simulation_model(cfg) -> dict[str, float]:
    """µs per physics step of the model as written and of the plant's simulation model, interleaved."""
    from aeromanip.plant.mjcf import build_mjcf

    def model(visual: bool, integrator: int) -> mujoco.MjModel:
        m = mujoco.MjModel.from_xml_string(
            build_mjcf(cfg.uam, cfg.sim.physics_dt, "rotors", "implicitfast", visual)
        )
        m.opt.integrator = integrator
        return m

    euler, implicit = mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    variants = {
        "full_implicitfast_us": model(True, implicit),
        "full_euler_us": model(True, euler),
        "bare_implicitfast_us": model(False, implicit),
        "plant_us": Plant(cfg).model,
    }
    datas = {}
    for key, m in variants.items():
        d = mujoco.MjData(m)
        d.qpos[2] = 1.0
        d.ctrl[cfg.uam.n_joints :] = d.act[:] = cfg.uam.m_total * cfg.uam.gravity / cfg.uam.uav.rotors.count
        datas[key] = d
    samples: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(200):
        for key, m in variants.items():
            t0 = time.perf_counter()
            mujoco.mj_step(m, datas[key], 100)
            samples[key].append((time.perf_counter() - t0) / 100 * 1e6)
    out = {k: statistics.median(v) for k, v in samples.items()}
    full = np.asarray(samples["full_implicitfast_us"])
    out["plant_over_full"] = float(np.median(np.asarray(samples["plant_us"]) / full))
    return out


def _period_paths(cfg, u: Inputs, s0: State, repeats: int) -> dict[str, dict[str, float]]:
    """The compiled and the Python period of the plant, alternated ``repeats`` times."""
    from aeromanip.plant.kernel import kernel_available

    paths = {"compiled": True, "python": False} if kernel_available() else {"python": False}
    plants = {name: Plant(cfg, compiled=flag) for name, flag in paths.items()}
    raw = np.empty(next(iter(plants.values())).sample_layout.width)
    samples: dict[str, dict[str, list[float]]] = {
        name: {"period_us": [], "overhead_us": [], "write_sample_us": []} for name in plants
    }

    def timed(fn, n: int) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - t0) / n * 1e6

    for _ in range(repeats):
        for name, plant in plants.items():
            plant.reset(s0, seed=0)
            out = samples[name]
            out["period_us"].append(timed(lambda p=plant: p.step(u, 0.025), 200))
            out["overhead_us"].append(timed(lambda p=plant: p.step(u, 0.0), 2000))
            out["write_sample_us"].append(timed(lambda p=plant: p.write_sample(raw), 2000))
    return {name: {k: statistics.median(v) for k, v in fig.items()} for name, fig in samples.items()}


def _path_agreement(cfg, commands: int = 30000) -> dict[str, object] | None:
    """Compare the compiled plant with the Python one: the controls of random commands, and closed loops."""
    from unittest import mock

    from aeromanip.experiment import run
    from aeromanip.plant.kernel import kernel_available

    if not kernel_available():
        return None
    compiled, python = Plant(cfg, compiled=True), Plant(cfg, compiled=False)
    alloc = python.allocator
    rng = np.random.default_rng(0)
    hover = cfg.uam.m_total * cfg.uam.gravity
    own = identical = 0
    worst = 0.0
    for _ in range(commands):
        u = Inputs(hover * (1 + 0.1 * rng.standard_normal()), 0.3 * rng.standard_normal(3), np.zeros(3))
        thrusts = alloc.P @ np.concatenate(([u.f_z], u.tau))
        if not np.all((thrusts >= alloc.t_min + 1e-9) & (thrusts <= alloc.t_max - 1e-9)):
            continue  # the kernel leaves these to the Python allocation
        compiled.step(u, 0.0)
        python.step(u, 0.0)
        own += 1
        identical += bool(np.array_equal(compiled.data.ctrl, python.data.ctrl))
        worst = max(worst, float(np.max(np.abs(compiled.data.ctrl - python.data.ctrl))))
    loops: dict[str, dict[str, object]] = {}
    for scenario in ("paper-s1", "paper-s2"):
        for controller in ("lpv-mpc", "ertf", "geometric", "nmpc"):
            a = run(scenario, controller, cfg, duration=40.0, seed=0)
            with mock.patch("aeromanip.plant.plant.kernel_available", return_value=False):
                b = run(scenario, controller, cfg, duration=40.0, seed=0)
            assert (a.meta.code_path["plant"], b.meta.code_path["plant"]) == ("compiled", "python")
            same, diff = True, 0.0
            for key, x in b.signals.items():
                if key.startswith("time."):
                    continue
                x, y = np.asarray(x), np.asarray(a.signals[key])
                if x.dtype.kind == "f":
                    same &= bool(np.array_equal(x, y, equal_nan=True))
                    both = np.isfinite(x) & np.isfinite(y)
                    diff = max(diff, float(np.max(np.abs(x[both] - y[both]), initial=0.0)))
                else:
                    same &= bool(np.array_equal(x, y))
            loops.setdefault(scenario, {})[controller] = {"identical": same, "max_abs_diff": diff}
    allocation = {"commands": commands, "compiled": own, "identical": identical, "max_abs_diff_N": worst}
    return {"allocation": allocation, "closed_loop": loops}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    cfg = load_config("paper")
    u = Inputs(cfg.uam.m_total * cfg.uam.gravity, np.array([0.02, -0.01, 0.005]), np.array([0.1, -0.1, 0.05]))
    s0 = State.hover(cfg.uam.n_joints, pos=np.array([0.0, 0.0, 1.0]))

    out: dict[str, object] = {}
    variants = {
        "physics_step_us": ("rotors", "RK4"),
        "physics_step_wrench_us": ("wrench", "RK4"),
        "physics_step_implicitfast_us": ("rotors", "implicitfast"),
    }
    for key, (mode, integrator) in variants.items():
        plant = Plant(cfg, PlantOptions(integrator=integrator), mode=mode)
        plant.reset(s0, seed=0)
        plant.step(u, 0.1)  # warm up; commands held afterwards
        out[key] = _median_us(lambda n, p=plant: p._advance(n), 2000, args.repeats)

    plant = Plant(cfg, mode="rotors")
    plant.reset(s0, seed=0)

    def periods(n: int) -> None:
        for _ in range(n):
            plant.step(u, 0.025)  # command write, 25 physics steps, measurement (State) read

    plant.reset(s0, seed=0)
    out["control_period_us"] = _median_us(periods, 200, args.repeats)
    out["control_period_per_step_us"] = out["control_period_us"] / 25

    def single_steps(n: int) -> None:
        for _ in range(n):
            plant.step(u, 0.001)

    plant.reset(s0, seed=0)
    out["python_step_1ms_us"] = _median_us(single_steps, 1000, args.repeats)
    out["period_paths"] = _period_paths(cfg, u, s0, args.repeats)
    out["path_agreement"] = _path_agreement(cfg)
    out["simulation_model"] = _simulation_model(cfg)
    out["target_physics_step_us"] = 10.0
    out["integrator"] = cfg.sim.integrator
    out["physics_dt_s"] = cfg.sim.physics_dt
    out["repeats"] = args.repeats
    out["mujoco"] = mujoco.__version__
    out["machine"] = platform.processor() or platform.machine()

    def _round(v):
        return (
            {k: _round(x) for k, x in v.items()}
            if isinstance(v, dict)
            else round(v, 3)
            if isinstance(v, float)
            else v
        )

    print(json.dumps({k: _round(v) for k, v in out.items()}, indent=2))


if __name__ == "__main__":
    main()
