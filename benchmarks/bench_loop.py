"""Benchmark of the closed loop: LMPC and attitude-reference steps, the runner's own cost, real-time factors.

Prints JSON. Sections (``--sections``, comma-separated; default all):

``cascade``
  lmpc_step_us             {median, p99}: one TranslationalLMPC step on the paper-s1 reference (preview of
                           N = 8 points), measured inside a geometric closed loop (so warm-started and with
                           the states the loop really visits)
  attitude_reference_us    {median, p99}: one AttitudeReference step (eqs. 19-21 and the body-rate law)
  outer_loop_us            {median, p99}: the whole outer loop (preview, LMPC, reaction terms, reference)
  control_step_us          {median, p99}: one whole cascade call of geometric
  outer_code_path          the outer loop's ``code_path``; where it is ``compiled`` the period calls
                           neither the Python LMPC nor the attitude reference, and their figures are null
                           (``bench_cascade.py``'s ``split_us`` splits the compiled call)
``integrators``
  real_time_factor         {RK4, implicitfast}: simulated / wall time of paper-s1 with geometric, plant
                           integrator RK4 and implicitfast (median of ``--repeats`` runs, each on a
                           cascade warmed by a 1 s run; ``runs``: every run's figure)
``runner``
  The runner's own cost, everything of a closed loop but the controller: paper-s1 run with a controller
  that replays the commands and infos a geometric run produced (so the plant visits the states of a real
  run and every info is recorded as in one), ``--repeats`` times. CPU time of the process (a shared
  machine's preemption left out), per simulated second, µs:
  runner_us_per_sim_s      {median, runs}: a ``--duration`` run minus a 1 s run (set-up cancels) over
                           duration - 1 s, replay included
  runner_wall_us_per_sim_s {median, runs}: the record's wall time of the loop / duration (load-sensitive)
  replay_us_per_sim_s      the replay controller's own calls (subtracted below)
  physics_us_per_sim_s     MuJoCo's ``mj_step`` alone over the same commands (25 steps per period)
  glue_us_per_sim_s        runner - replay - physics: the Python work around the physics
  stages_us_per_period     one control period's pieces, each timed alone over the run's states: the plant's
                           overhead (``Plant.step`` without a physics step: the command write and the
                           read-out, on the plant's default path), the raw state/actuation sample, the
                           reference (in the runner's batches of 64 samples where the tree evaluates it
                           ahead), the record of a command and its
                           info (and its finiteness test, a stage apart in trees that time it apart);
                           ``rest`` is the glue none of them covers
                           (signal writes, checks, bookkeeping); ``sensor_noise_when_on`` (not in the
                           paper config, so not in the sum) the sensor model with position, rate and
                           joint-rate noise
``rtf``
  rtf                      {controller: {median, runs, cpu_median, cpu_runs}}: real-time factor of
                           ``--controllers`` on paper-s1 for ``--duration`` s, after a 1 s warm-up run: the
                           record's own figure (wall time of the loop) and simulated over CPU time (a run
                           minus a 1 s run, so the set-up cancels)

With ``--against SRC`` the ``runner`` and ``rtf`` sections run ``--rounds`` times in child processes,
alternating the source tree SRC (e.g. an exported older commit's ``src``) and this one, and the output is
each tree's medians over the rounds, its best round (least disturbed by other work on the machine) and
the new/old ratio of the medians.

Usage: python benchmarks/bench_loop.py [--duration 40] [--repeats 3] [--sections runner,rtf]
       [--controllers geometric,lpv-mpc] [--against OLD/src --rounds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from aeromanip import load_config
from aeromanip.controllers.registry import make_controller
from aeromanip.experiment import run

SECTIONS = ("cascade", "integrators", "runner", "rtf")


def _stats(samples_s: list[float]) -> dict[str, float]:
    a = np.asarray(samples_s) * 1e6
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "n": int(a.size)}


class _Timed:
    """Wraps a callable and keeps the wall time of each call."""

    def __init__(self, fn):
        self.fn, self.samples = fn, []

    def __getattr__(self, name):
        return getattr(self.fn, name)

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = self.fn(*args, **kwargs)
        self.samples.append(time.perf_counter() - t0)
        return out


class _Capture:
    """A controller that forwards to ``inner`` and keeps every (command, info) it returned."""

    def __init__(self, inner):
        self.inner, self.calls = inner, []
        self.dt, self.name, self.limits = inner.dt, inner.name, getattr(inner, "limits", None)

    def reset(self) -> None:
        self.inner.reset()
        self.calls = []

    def __call__(self, t, measurement, ref, preview=None):
        out = self.inner(t, measurement, ref, preview=preview)
        self.calls.append(out)
        return out


class _Replay:
    """A controller that returns recorded (command, info) pairs in order, timing its own calls."""

    def __init__(self, capture: _Capture):
        self.calls, self.dt, self.name, self.limits = capture.calls, capture.dt, "replay", capture.limits
        self.k, self.spent = 0, 0.0

    def reset(self) -> None:
        self.k = 0

    def __call__(self, t, measurement, ref, preview=None):
        t0 = time.perf_counter()
        out = self.calls[self.k]
        self.k += 1
        self.spent += time.perf_counter() - t0
        return out


_CLOCK = time.process_time  # CPU time: on a shared machine, time spent descheduled is left out


def _per_call_us(fn, args_list: list, repeats: int = 5) -> float:
    """Median over ``repeats`` of the mean CPU time of ``fn(*args)`` over ``args_list``, µs."""
    samples = []
    for _ in range(repeats):
        t0 = _CLOCK()
        for a in args_list:
            fn(*a)
        samples.append((_CLOCK() - t0) / len(args_list) * 1e6)
    return float(np.median(samples))


def _physics_us(cfg, capture: _Capture, spec) -> float:
    """CPU time of MuJoCo's steps alone (µs per control period) under the captured commands."""
    from aeromanip.plant import Plant

    plant = Plant(cfg, spec.disturbances.plant_options(cfg.sim.integrator))
    x0 = spec.initial.state(cfg.uam.n_joints)
    plant.reset(x0, seed=0)
    # The commands' MuJoCo controls, computed up front (the plant's own write), then only mj_step is timed.
    ctrls = []
    for u, _ in capture.calls:
        plant.step(u, 0.0)
        ctrls.append(plant.data.ctrl.copy())
    plant.reset(x0, seed=0)
    m, d, nstep = plant.model, plant.data, round(capture.dt / cfg.sim.physics_dt)
    t0 = _CLOCK()
    for c in ctrls:
        d.ctrl[:] = c
        mujoco.mj_step(m, d, nstep)
    return (_CLOCK() - t0) / len(ctrls) * 1e6


def _reference_us(reference, periods: int, dt: float) -> float:
    """CPU µs per control period of the reference as the runner evaluates it: in batches of 64 samples
    written into record rows where the tree has ``evaluate``, else one call per sample."""
    if not hasattr(reference, "evaluate"):
        return _per_call_us(reference, [(k * dt,) for k in range(periods)])
    rows = np.empty((64, 1 + reference.row_width))
    batches = [([(k + i) * dt for i in range(min(64, periods - k))],) for k in range(0, periods, 64)]

    def batch(times: list[float]) -> None:
        block = rows[: len(times)]
        block[:, 0] = times
        reference.evaluate(times, block[:, 1:])

    return _per_call_us(batch, batches) * len(batches) / periods


def _stages(cfg, capture: _Capture, reference, spec, dt: float) -> dict[str, float]:
    """CPU µs per control period of each piece of the loop, timed alone over the run's states."""
    from aeromanip.experiment import runner as runner_mod
    from aeromanip.experiment.records import RecordBuilder
    from aeromanip.plant import Plant
    from aeromanip.plant.state_io import read_state

    plant = Plant(cfg, spec.disturbances.plant_options(cfg.sim.integrator))
    x0 = spec.initial.state(cfg.uam.n_joints)
    plant.reset(x0, seed=0)
    nstep = round(dt / cfg.sim.physics_dt)
    qs = []
    for u, _ in capture.calls:
        qs.append((plant.data.qpos.copy(), plant.data.qvel.copy()))
        plant.step(u, nstep * cfg.sim.physics_dt)
    states = [read_state(qp, qv) for qp, qv in qs]
    cmds = [(u, 0.0) for u, _ in capture.calls]
    out = {
        # step(u, 0): the command write and the read-out after it (no physics step)
        "plant_overhead": _per_call_us(plant.step, cmds),
        "reference": _reference_us(reference, len(cmds), dt),
    }
    if hasattr(plant, "write_sample"):
        row = np.empty(plant.sample_layout.width)
        out["sample"] = _per_call_us(plant.write_sample, [(row,)] * len(cmds))
    if hasattr(runner_mod, "_SAMPLE_SIGNALS"):  # statuses as codes in a pack
        packs = {"status": tuple(f"status.{lp}" for lp in runner_mod.LOOPS)}
        packs.update(getattr(runner_mod, "_TUBE_PACKS", {}))
        rec = RecordBuilder(len(cmds), cfg.uam.n_joints, cfg.uam.uav.rotors.count, packs=packs)
        rows = runner_mod._CommandRows(rec, cfg)
    else:
        rec = RecordBuilder(len(cmds), cfg.uam.n_joints, cfg.uam.uav.rotors.count)
        rows = runner_mod._CommandRows(rec.buf, cfg)
    out["command_record"] = _per_call_us(rows.record, [(k, u, i) for k, (u, i) in enumerate(capture.calls)])
    if hasattr(rows, "finite"):  # a tree whose record does not test the command itself
        out["command_finite"] = _per_call_us(rows.finite, [(u,) for u, _ in capture.calls])
    noise_std = {"noise_pos": 0.01, "noise_omega": 0.01, "noise_dq": 0.01}
    noisy = load_config("paper", overrides={"sim": noise_std})
    noise, rng = Plant(noisy).noise, np.random.default_rng(0)
    out["sensor_noise_when_on"] = _per_call_us(noise.apply, [(s, rng) for s in states])
    return out


def runner_section(duration: float, repeats: int) -> dict[str, object]:
    """The runner's own cost (see the module docstring)."""
    from aeromanip.scenarios import ScenarioReference, get_scenario

    cfg = load_config("paper")
    spec = get_scenario("paper-s1")
    capture = _Capture(make_controller("geometric", cfg))
    run("paper-s1", capture, cfg, duration=duration)
    replay = _Replay(capture)
    run("paper-s1", replay, cfg, duration=1.0)  # imports and first calls outside the measurement
    walls, cpus, replays = [], [], []
    for _ in range(repeats):
        # CPU time of a run of `duration` minus that of a 1 s run: the set-up (plant, buffers, metadata)
        # cancels, leaving the per-period work of duration - 1 simulated seconds.
        c0 = _CLOCK()
        run("paper-s1", replay, cfg, duration=1.0)
        c1 = _CLOCK()
        replay.spent = 0.0
        rec = run("paper-s1", replay, cfg, duration=duration)
        c2 = _CLOCK()
        if rec.meta.status != "COMPLETE":
            raise RuntimeError(f"the replayed run ended {rec.meta.status}: {rec.meta.message}")
        cpus.append(((c2 - c1) - (c1 - c0)) / (duration - 1.0) * 1e6)
        walls.append(rec.meta.wall_time_s / duration * 1e6)
        replays.append(replay.spent / duration * 1e6)
    reference = ScenarioReference(spec, cfg.uam.n_joints)
    per_s = 1.0 / replay.dt  # control periods per simulated second
    physics = float(np.median([_physics_us(cfg, capture, spec) for _ in range(3)])) * per_s
    cpu, spent = float(np.median(cpus)), float(np.median(replays))
    stages = _stages(cfg, capture, reference, spec, replay.dt)
    glue_period = (cpu - spent - physics) / per_s
    covered = sum(v for k, v in stages.items() if k != "sensor_noise_when_on")
    stages["rest"] = glue_period - covered
    return {
        "runner_us_per_sim_s": {"median": cpu, "runs": [round(x, 1) for x in cpus]},
        "runner_wall_us_per_sim_s": {"median": float(np.median(walls)), "runs": [round(x, 1) for x in walls]},
        "replay_us_per_sim_s": spent,
        "physics_us_per_sim_s": physics,
        "glue_us_per_sim_s": cpu - spent - physics,
        "glue_us_per_period": glue_period,
        "stages_us_per_period": stages,
        "periods_per_sim_s": per_s,
        "duration_s": duration,
    }


def rtf_section(controllers: list[str], duration: float, repeats: int) -> dict[str, object]:
    """Real-time factor of each controller on paper-s1 (median of ``repeats`` runs): the record's own
    (wall time of the loop) and one from CPU time, (duration - 1 s) / (CPU of a ``duration`` run minus
    CPU of a 1 s run)."""
    cfg = load_config("paper")
    out = {}
    for name in controllers:
        cascade = make_controller(name, cfg)
        run("paper-s1", cascade, cfg, duration=1.0)  # first calls outside the measurement
        runs, cpu_rtf = [], []
        for _ in range(repeats):
            c0 = _CLOCK()
            run("paper-s1", cascade, cfg, duration=1.0)
            c1 = _CLOCK()
            runs.append(run("paper-s1", cascade, cfg, duration=duration))
            c2 = _CLOCK()
            cpu_rtf.append((duration - 1.0) / ((c2 - c1) - (c1 - c0)))
        out[name] = {
            "median": float(np.median([r.meta.real_time_factor for r in runs])),
            "runs": [round(r.meta.real_time_factor, 1) for r in runs],
            "cpu_median": float(np.median(cpu_rtf)),
            "cpu_runs": [round(x, 1) for x in cpu_rtf],
            "status": sorted({r.meta.status for r in runs}),
        }
    return out


def cascade_section(duration: float) -> dict[str, object]:
    """LMPC, attitude reference, outer loop and whole-step times of geometric on paper-s1."""
    cfg = load_config("paper")
    cascade = make_controller("geometric", cfg)
    run("paper-s1", cascade, cfg, duration=1.0)  # warm caches and imports
    lmpc = cascade.outer.lmpc = _Timed(cascade.outer.lmpc)
    aref = cascade.outer.attitude_reference = _Timed(cascade.outer.attitude_reference)
    rec = run("paper-s1", cascade, cfg, duration=duration)
    # A compiled outer period calls neither Python object (bench_cascade.py splits its one call).
    return {
        "outer_code_path": cascade.outer.code_path,
        "lmpc_step_us": _stats(lmpc.samples) if lmpc.samples else None,
        "attitude_reference_us": _stats(aref.samples) if aref.samples else None,
        "outer_loop_us": _stats([s for s in rec["time.outer"] if np.isfinite(s)]),
        "control_step_us": _stats([s for s in rec["time.step"] if np.isfinite(s)]),
    }


def integrators_section(duration: float, repeats: int) -> dict[str, object]:
    """Real-time factor of geometric under both plant integrators."""
    rtf = {}
    for integrator in ("RK4", "implicitfast"):
        c = load_config("paper", overrides={"sim": {"integrator": integrator}})
        casc = make_controller("geometric", c)
        run("paper-s1", casc, c, duration=1.0)  # first calls outside the measurement
        runs = [run("paper-s1", casc, c, duration=duration) for _ in range(repeats)]
        rtf[integrator] = {
            "real_time_factor": float(np.median([r.meta.real_time_factor for r in runs])),
            "runs": [round(r.meta.real_time_factor, 1) for r in runs],
            "status": sorted({r.meta.status for r in runs}),
        }
    return {"real_time_factor": rtf, "default_integrator": load_config("paper").sim.integrator}


def _against(args: argparse.Namespace) -> dict[str, object]:
    """Alternate child runs of the runner and rtf sections on the old tree and this one."""
    here = Path(__file__).resolve()
    trees = {"old": str(Path(args.against).resolve()), "new": str(here.parents[1] / "src")}
    results: dict[str, list[dict]] = {"old": [], "new": []}
    sections = [s for s in args.sections.split(",") if s in ("runner", "rtf")]
    for _ in range(args.rounds):
        for tag, src in trees.items():
            env = dict(os.environ, PYTHONPATH=src)
            cmd = [sys.executable, str(here), "--sections", ",".join(sections)]
            cmd += ["--duration", str(args.duration), "--repeats", str(args.repeats)]
            cmd += ["--controllers", args.controllers]
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            results[tag].append(json.loads(proc.stdout))
    out: dict[str, object] = {"trees": trees, "rounds": args.rounds}
    keys = []
    if "runner" in sections:
        names = ("runner_us_per_sim_s", "runner_wall_us_per_sim_s", "glue_us_per_sim_s")
        names += ("physics_us_per_sim_s",)
        keys += [("runner", k) for k in names]
    if "rtf" in sections:
        keys += [("rtf", c) for c in args.controllers.split(",")]
    if "rtf" in sections:
        keys += [("rtf", c, "cpu_median") for c in args.controllers.split(",")]
    for sec, key, *field in keys:
        row = {}
        for tag in trees:
            vals = []
            for r in results[tag]:
                v = r[sec][key]
                vals.append(v[field[0] if field else "median"] if isinstance(v, dict) else v)
            # best: the least disturbed round (largest real-time factor, smallest cost)
            best = max(vals) if sec == "rtf" else min(vals)
            row[tag] = {"median": float(np.median(vals)), "best": best, "rounds": [round(v, 1) for v in vals]}
        row["new_over_old"] = row["new"]["median"] / row["old"]["median"]
        out[".".join([sec, key, *field])] = row
    if "runner" in sections:
        stages = {tag: [r["runner"]["stages_us_per_period"] for r in results[tag]] for tag in trees}
        out["runner.stages_us_per_period"] = {
            tag: {k: float(np.median([s.get(k, np.nan) for s in rows])) for k in rows[0]}
            for tag, rows in stages.items()
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sections", default=",".join(SECTIONS))
    ap.add_argument("--controllers", default="geometric,lpv-mpc")
    ap.add_argument("--against", default=None, help="an older source tree to alternate with (its src/)")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    sections = args.sections.split(",")
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        ap.error(f"--sections: unknown {unknown}; choose from {', '.join(SECTIONS)}")
    if args.against is not None:
        out = _against(args)
    else:
        out = {}
        if "cascade" in sections:
            out["cascade"] = cascade_section(args.duration)
        if "integrators" in sections:
            out["integrators"] = integrators_section(args.duration, args.repeats)
        if "runner" in sections:
            out["runner"] = runner_section(args.duration, args.repeats)
        if "rtf" in sections:
            out["rtf"] = rtf_section(args.controllers.split(","), args.duration, args.repeats)
        out["targets"] = {"lmpc_median_us": 100.0, "real_time_factor": 100.0}
    out["duration_s"] = args.duration
    out["load_average"] = os.getloadavg()
    out["machine"] = platform.processor() or platform.machine()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
