"""The command line: listings, a short run, and bad input (one line on stderr, exit code 2)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest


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
    assert sorted(p.name for p in out.iterdir()) == ["meta.json", "metrics.json", "record.npz"]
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
