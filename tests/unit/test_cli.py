"""The command line: listings, short runs, bad input (one line on stderr, exit code 2, nothing written),
``check`` and ``--check`` (nothing built), the summary table, SIGTERM, concurrent writers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from aeromanip.experiment import load_record


def _cli(*args, cwd=None, **env_vars):
    env = dict(os.environ, **env_vars)
    return subprocess.run(
        [sys.executable, "-m", "aeromanip.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


def test_listings():
    r = _cli("scenarios")
    assert r.returncode == 0
    assert [ln.split()[0] for ln in r.stdout.splitlines()] == ["hover", "paper-s1", "paper-s2", "tune"]
    r = _cli("controllers")
    assert r.returncode == 0 and "geometric" in r.stdout.split()


def test_run_writes_record_meta_and_metrics(tmp_path):
    out = tmp_path / "run"
    r = _cli(
        "run", "hover", "--controller", "geometric", "--duration", "0.5", "--seed", "7", "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["meta.json", "metrics.json", "record.parquet"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "COMPLETE" and m["scenario"] == "hover" and m["controller"] == "geometric"
    assert set(m["iae"]) == {"x", "y", "z", "phi", "theta", "psi", "q1", "q2", "q3"}
    assert set(m["rmse"]) == set(m["iae"])
    assert set(m["timing"]["control_step_ms"]) == {"median", "p99", "max"}
    assert m["timing"]["real_time_factor"] > 0
    assert m["fallbacks"] == 0 and m["infeasible"] == 0
    assert json.loads((out / "meta.json").read_text())["seed"] == 7


def test_scenario_file_path(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('name = "file"\nduration = 0.2\n[initial]\npos = [0.0, 0.0, 1.0]\n[uav.z]\noffset = 1.0\n')
    r = _cli("run", str(p), "--controller", "geometric", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["scenario"] == "file"


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "paper-s9", "--controller", "geometric"], "unknown scenario"),
        (["run", "hover", "--controller", "pid"], "unknown controller"),
        (["run", "hover"], "--controller"),
        (["run", "hover", "--controller", "geometric", "--config", "CFG_BAD"], "uam.uav.mass"),
        (["run", "hover", "--controller", "geometric", "--config", "CFG_DT"], "controller.attitude.dt"),
        (["run", "hover", "--controller", "geometric", "--config", "missing.toml"], "config"),
        (["run", "SCN_BAD", "--controller", "geometric"], "scenario.joints.period"),
        (["run", "hover", "--controller", "geometric", "--out", "OUT_RO"], "not writable"),
        (["run", "hover", "--controller", "geometric", "--duration", "-1"], "--duration"),
        (["fly"], "invalid choice"),
    ],
)
def test_bad_input_gives_one_line_and_exit_code_2(tmp_path, args, needle):
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "paper"\n[uam.uav]\nmass = -1.0\ninertia = [0.18, 0.18, 0.3]\n')
    dt = tmp_path / "dt.toml"
    dt.write_text('base = "paper"\n[controller.attitude]\ndt = 0.0255\n')
    scn = tmp_path / "scn.toml"
    scn.write_text('name = "x"\nduration = 1.0\n[joints]\nperiod = -2.0\n')
    ro = tmp_path / "file-not-dir"
    ro.write_text("")  # a file where the output folder should go: not writable as a folder
    subst = {"CFG_BAD": str(bad), "CFG_DT": str(dt), "SCN_BAD": str(scn), "OUT_RO": str(ro / "sub")}
    r = _cli(*[subst.get(a, a) for a in args], cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("aeromanip: error:") and needle in lines[0], lines[0]
    assert "Traceback" not in r.stderr


def test_bad_codegen_backend_gives_one_line_and_exit_code_2(tmp_path):
    r = _cli("run", "hover", "--controller", "geometric", "--out", str(tmp_path), AEROMANIP_CODEGEN="fortran")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "AEROMANIP_CODEGEN: expected c, python or auto, got 'fortran'" in lines[0]


# ------------------------------------------------------------------------------------------------
# Bad input and faults: one line naming the field and the fix, exit 2, nothing written
# ------------------------------------------------------------------------------------------------
_FILES = {
    "ROTOR99": 'name = "r"\nduration = 1.0\n[[disturbances.rotor_failures]]\nrotor = 99\n',
    "WEAK": 'base = "paper"\n[uam.uav.rotors]\nthrust_max = 5.0\n',
    "JOINT5": 'name = "j"\nduration = 1.0\n[joints]\namplitude = 5.0\nsigns = [1, -1, 1]\n',
    "TILT": 'name = "t"\nduration = 1.0\n[initial]\neuler = [1.5, 0.0, 0.0]\n',
    "INERTIA": 'base = "paper"\n[uam.uav]\nmass = 5.0\ninertia = [0.1, 0.1, 0.3]\n',
}


def _main(capsys, *args):
    from aeromanip.cli import main

    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["run", "paper-s1", "--controller", "geometric", "--seed", "-3"], ["--seed", "from 0"]),
        (["run", "ROTOR99", "--controller", "geometric"], ["rotor_failures[0].rotor", "0..5"]),
        (
            ["run", "hover", "--controller", "geometric", "--duration", "1e8"],
            ["--duration", "fits on the disk", "4000000001 samples need up to"],
        ),
        (["run", "hover", "--controller", "geometric", "--duration", "0.001"], ["0.025 s or 0.05 s"]),
        (["run", "hover", "--controller", "geometric", "--duration", "0.0333"], ["0.025 s or 0.05 s"]),
        (["run", "hover", "--controller", "geometric", "--config", "WEAK"], ["thrust_max", "65.28 N"]),
        (["run", "JOINT5", "--controller", "geometric"], ["scenario.joints.amplitude", "[-2, 2]"]),
        (["run", "TILT", "--controller", "geometric"], ["scenario.initial.euler", "limit 1.4"]),
        (["run", "hover", "--controller", "geometric", "--config", "INERTIA"], ["uam.uav.inertia", "I_z"]),
        (["reproduce", "--controllers", "lpv-mpc,foo", "--quick"], ["--controllers", "'foo'", "geometric"]),
        (["run", "hover", "--controller", "geometric", "--config", "papr"], ["config", "'papr'"]),
        (["reproduce", "--seed", "-1", "--quick"], ["--seed"]),
        (["check", "ROTOR99"], ["rotor_failures[0].rotor"]),
    ],
)
def test_each_bad_input_is_one_line_before_anything_runs(tmp_path, monkeypatch, capsys, args, needles):
    monkeypatch.chdir(tmp_path)
    for key, text in _FILES.items():
        (tmp_path / f"{key.lower()}.toml").write_text(text)
    argv = [f"{a.lower()}.toml" if a in _FILES else a for a in args]
    code, out, err = _main(capsys, *argv)
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aeromanip: error:"), err
    for n in needles:
        assert n in lines[0], lines[0]
    assert "expected later" not in err and "site-packages" not in err and "/data/" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{k.lower()}.toml" for k in _FILES)


def test_version(capsys):
    from aeromanip import __version__

    with pytest.raises(SystemExit) as e:
        _main(capsys, "--version")
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"aeromanip {__version__}"


def test_check_validates_files_without_running(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text('name = "g"\nduration = 1.0\n[initial]\npos = [0.0, 0.0, 1.0]\n[uav.z]\noffset = 1.0\n')
    bad = tmp_path / "bad.toml"
    bad.write_text(_FILES["ROTOR99"])
    code, out, err = _main(capsys, "check", str(good), "paper", "paper-s2")
    assert code == 0 and out.splitlines() == [
        f"ok: {good} (scenario g)",
        "ok: paper (config paper)",
        "ok: paper-s2 (scenario paper-s2)",
    ]
    code, out, err = _main(capsys, "check", str(good), str(bad), "--json")
    assert code == 2
    doc = json.loads(out)
    assert [r["error"] is None for r in doc["results"]] == [True, False]
    assert len(err.strip().splitlines()) == 1 and str(bad) in err


def test_run_check_builds_nothing_and_writes_nothing(tmp_path, capsys):
    out_dir = tmp_path / "deep" / "out"
    code, out, err = _main(
        capsys, "run", "paper-s1", "--controller", "lpv-mpc", "--check", "--json", "--out", str(out_dir)
    )
    assert code == 0, err
    doc = json.loads(out)
    assert (doc["check"], doc["steps"], doc["duration_s"]) == ("ok", 1600, 40.0)
    assert not (tmp_path / "deep").exists()
    code, out, err = _main(capsys, "reproduce", "--check", "--quick", "--out", str(out_dir))
    assert code == 0 and "nothing was run" in out and not (tmp_path / "deep").exists()


def test_run_prints_a_table_or_json_or_one_line(tmp_path, capsys):
    base = ["run", "hover", "--controller", "geometric", "--duration", "0.25"]
    code, out, err = _main(capsys, *base, "--out", str(tmp_path / "a"))
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("COMPLETE: hover with geometric, 0.25 s simulated")
    states = [ln.split()[0] for ln in lines[2:11]]
    assert states == ["x", "y", "z", "phi", "theta", "psi", "q1", "q2", "q3"]
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert float(lines[2].split()[1]) == pytest.approx(metrics["iae"]["x"], rel=1e-3)  # printed to 4 digits
    assert any("control step: median" in ln for ln in lines) and "setup" in lines[-1]
    assert "setting up geometric" in err
    code, out, err = _main(capsys, *base, "--quiet", "--out", str(tmp_path / "b"))
    assert code == 0 and len(out.splitlines()) == 1 and err == ""
    code, out, err = _main(capsys, *base, "--json", "--out", str(tmp_path / "c"))
    doc = json.loads(out)
    assert (
        doc["status"] == "COMPLETE" and doc["simulated_s"] == 0.25 and set(doc["iae"]) == set(metrics["iae"])
    )
    assert doc["setup_s"] >= 0.0 and doc["simulation_wall_s"] > 0.0


def test_a_scenario_file_shadowing_a_registered_name_warns_and_is_recorded(tmp_path, capsys):
    p = tmp_path / "mine.toml"
    p.write_text(
        'name = "paper-s1"\nduration = 0.25\n[initial]\npos = [0.0, 0.0, 1.0]\n[uav.z]\noffset = 1.0\n'
    )
    code, out, err = _main(
        capsys, "run", str(p), "--controller", "geometric", "--quiet", "--out", str(tmp_path / "o")
    )
    assert code == 0
    assert err.count("\n") == 1 and err.startswith("aeromanip: warning: scenario file")
    meta = json.loads((tmp_path / "o" / "meta.json").read_text())
    from aeromanip.scenarios import get_scenario

    assert meta["scenario"] == "paper-s1" and meta["scenario_source"] == str(p.resolve())
    assert meta["scenario_digest"] != get_scenario("paper-s1").digest()
    assert meta["scenario_digest"] in err


def test_sigterm_ends_a_run_with_its_partial_record(tmp_path):
    """SIGTERM once the closed loop runs: exit 130, a complete INTERRUPTED record of what ran."""
    out = tmp_path / "o"
    p = subprocess.Popen(
        [sys.executable, "-m", "aeromanip.cli", "run", "paper-s1", "--controller", "geometric"]
        + ["--duration", "400", "--out", str(out)],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    for line in p.stderr:  # the end of set-up: "aeromanip: setting up geometric ... 0.7 s"
        if "setting up" in line and line.rstrip().endswith(" s"):
            break
    time.sleep(1.0)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    meta = json.loads((out / "meta.json").read_text())
    assert meta["status"] == "INTERRUPTED" and "SIGTERM" in meta["message"]
    n = load_record(out).t.size
    assert meta["steps"] == n and 0 < n < 16001
    assert json.loads((out / "metrics.json").read_text())["duration_s"] == pytest.approx((n - 1) * 0.025)
    assert not [q for q in tmp_path.iterdir() if ".tmp-" in q.name]


def test_two_runs_into_one_folder_leave_one_complete_result(tmp_path):
    out = tmp_path / "same"
    args = ["-m", "aeromanip.cli", "run", "hover", "--controller", "geometric", "--quiet", "--out", str(out)]
    procs = [
        subprocess.Popen(
            [sys.executable, *args, "--duration", d], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for d in ("0.5", "1.0")
    ]
    for p in procs:
        p.communicate(timeout=300)
        assert p.returncode == 0
    meta = json.loads((out / "meta.json").read_text())
    metrics = json.loads((out / "metrics.json").read_text())
    t_end = float(load_record(out).t[-1])
    assert meta["duration_s"] in (0.5, 1.0)
    assert t_end == pytest.approx(meta["duration_s"]) and metrics["duration_s"] == pytest.approx(t_end)
    assert sorted(q.name for q in tmp_path.iterdir()) == ["same"]


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP"])
def test_stop_signals_raise_keyboard_interrupt_with_their_name(name):
    from aeromanip.experiment.runner import catch_stop_signals

    sig = getattr(signal, name)
    before = signal.getsignal(sig)
    restore = catch_stop_signals()
    try:
        with pytest.raises(KeyboardInterrupt, match=name):
            os.kill(os.getpid(), sig)
            time.sleep(1.0)  # the handler runs at the next bytecode; never reached
    finally:
        restore()
    assert signal.getsignal(sig) is before
