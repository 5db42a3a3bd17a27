"""``aeromanip reproduce --quick``: the report has every Table III row and every figure, runs resume, bad
input is one line with exit code 2; the report's tables, tube figures and the README block from synthetic
data.

The quick study runs the registered controllers among ``lpv-mpc``, ``ertf``, ``geometric`` (the others are
reported as not available), 6 s per run; with ``geometric`` alone it takes ~10 s here.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.image import imread

from aeromanip.controllers.registry import UnknownController, controller_names
from aeromanip.experiment import Record, RecordBuilder
from aeromanip.reporting import figures, readme, report, tables

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ROWS = ["x (m·s)", "y (m·s)", "z (m·s)", "φ (rad·s)", "θ (rad·s)", "ψ (rad·s)"]


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "aeromanip.cli", *args],
        capture_output=True,
        text=True,
        env=dict(os.environ, MPLBACKEND="Agg"),
        timeout=600,
    )


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "paper"
    r = _cli("reproduce", "--quick", "--out", str(out))
    return out, r


def _iae_table(text: str) -> list[str]:
    # The first table of the IAE section (the ranking table follows it).
    sec = text.split("## IAE (Table III)", 1)[1].splitlines()
    start = next(i for i, ln in enumerate(sec) if ln.startswith("| "))
    rows = []
    for ln in sec[start:]:
        if not ln.startswith("| "):
            break
        rows.append(ln)
    return rows


def test_quick_report_has_every_row_and_column(quick, paper_cfg):
    out, r = quick
    assert r.returncode == 0, r.stderr
    text = (out / "report.md").read_text()
    ran = [c for c in report.PAPER_CONTROLLERS if c in controller_names()]
    missing = [c for c in report.PAPER_CONTROLLERS if c not in controller_names()]
    assert ran, "no paper controller is registered"
    rows = _iae_table(text)
    labels = [ln.split("|")[1].strip() for ln in rows]
    n = paper_cfg.uam.n_joints
    assert labels[2:] == ROWS + [f"q{i + 1} (rad·s)" for i in range(n)]
    head = rows[0]
    for s in report.PAPER_SCENARIOS:
        for c in ran:
            assert f"{s} {c}" in head
    assert "paper-s1 LPV+MPC (paper)" in head and "paper-s1 ERTF (paper)" in head
    # The paper's printed values sit beside ours, and every cell of ours is a number.
    x_row = [c.strip() for c in rows[2].split("|")[2:-1]]
    assert "2.35" in x_row and "3.39" in x_row
    assert all(re.fullmatch(r"[-0-9.e+]+", c) for c in x_row), x_row
    assert "not published" in text and "ranking" in text
    for c in missing:  # reported on stderr and in the report, not a failure
        assert f"'{c}' is not available" in r.stderr
        assert f"`{c}`: not available" in text
    # Timing section with a link to each run's metrics.json, which exists and carries its run key.
    assert "## Solver timing" in text
    for s in report.PAPER_SCENARIOS:
        for c in ran:
            link = f"{s}/{c}/metrics.json"
            assert f"]({link})" in text
            m = json.loads((out / link).read_text())
            assert m["status"] == "COMPLETE" and m["run_key"]["duration_s"] == report.QUICK_DURATION_S
            assert {p.name for p in (out / s / c).iterdir()} >= {"record.npz", "meta.json", "metrics.json"}


def test_quick_report_has_every_figure_as_png(quick):
    out, _ = quick
    text = (out / "report.md").read_text()
    expected = report.figure_files(report.PAPER_SCENARIOS)
    assert len(expected) == 8 * len(report.PAPER_SCENARIOS)
    assert sorted(re.findall(r"\]\((figures/[^)]+\.png)\)", text)) == sorted(expected)
    for rel in expected:
        p = out / rel
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC, rel
        assert len(data) > 8000, (rel, len(data))
        img = imread(p)
        assert img.shape[0] >= 200 and img.shape[1] >= 400, (rel, img.shape)
        assert float(img[..., :3].std()) > 0.01, rel  # not a blank image
    assert not list(out.rglob("*.tmp")), "temporary files left behind"


def test_resume_reuses_matching_runs_and_reruns_changed_ones(tmp_path):
    out = tmp_path / "r"
    args = ("reproduce", "--controllers", "geometric", "--duration", "0.5", "--out", str(out))
    assert _cli(*args).returncode == 0
    m1 = (out / "paper-s1" / "geometric" / "metrics.json").read_bytes()
    r = _cli(*args, "--resume")
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("reused (--resume)") == 2 and "running" not in r.stderr
    assert (out / "paper-s1" / "geometric" / "metrics.json").read_bytes() == m1
    r = _cli(*args, "--resume", "--seed", "3")  # another seed is another run
    assert r.returncode == 0 and r.stderr.count("running 0.5 s") == 2, r.stderr
    assert json.loads((out / "paper-s1" / "geometric" / "metrics.json").read_text())["run_key"]["seed"] == 3


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--controllers", "pid"], "unknown controller 'pid'"),
        (["--controllers", "geometric,nope"], "unknown controller 'nope'"),
        (["--controllers", ","], "--controllers"),
        (["--out", "FILE"], "not writable"),
        (["--duration", "0"], "--duration"),
        (["--config", "missing.toml"], "config"),
    ],
)
def test_bad_input_gives_one_line_and_exit_code_2(tmp_path, extra, needle):
    f = tmp_path / "file-not-dir"
    f.write_text("")
    args = ["reproduce", "--out", str(tmp_path / "o"), *extra]
    args = [str(f) if a == "FILE" else a for a in args]
    r = _cli(*args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_unknown_controller_is_an_error(tmp_path):
    """A typo in a controller name stops the study before anything runs (no output folder is written)."""
    with pytest.raises(UnknownController, match="unknown controller 'geometrc'"):
        report.reproduce(
            report.ReproduceOptions(
                out=tmp_path / "o",
                controllers=("geometrc", "geometric"),
                scenarios=("paper-s1",),
                duration=0.3,
            ),
            log=lambda _: None,
        )
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------------------------
# Tables and figures from synthetic data
# ------------------------------------------------------------------------------------------------
def _metrics(status="COMPLETE", scale=1.0):
    keys = tables.state_names(3)
    return {
        "status": status,
        "duration_s": 40.0,
        "iae": {k: scale * (i + 1) for i, k in enumerate(keys)},
        "timing": {
            "control_step_ms": {"median": 0.4, "p99": 0.9, "max": 2.0},
            "loops_ms": {
                lp: {"median": 0.1, "p99": 0.2, "max": 0.3, "count": 10}
                for lp in ("outer", "attitude", "arm")
            },
            "real_time_factor": 55.0,
        },
        "fallbacks": 1,
        "infeasible": 0,
    }


def test_tables_rank_and_show_tube_columns_only_when_present():
    m = {"paper-s1": {"lpv-mpc": _metrics(scale=0.5), "ertf": _metrics("DIVERGED")}}
    t = tables.iae_table(m, ["paper-s1"], ["lpv-mpc", "ertf"])
    assert "paper-s1 ertf †" in t and "| x (m·s) | 0.5 | 1 | 2.35 | 3.39 |" in t
    rk = tables.ranking_table(m, ["paper-s1"], ["lpv-mpc", "ertf"])
    assert "| ψ (rad·s) | lpv-mpc | lpv-mpc = ertf |" in rk  # the diverged run takes no part
    assert "containment" not in tables.timing_table(m, ["paper-s1"], ["lpv-mpc", "ertf"])
    m["paper-s1"]["lpv-mpc"] |= {
        "tube": {"attitude_containment": 0.995, "arm_containment": 1.0},
        "rate_bound_exceeded": 3,
        "offset_bound_exceeded": {"attitude": 2, "arm": 1},
    }
    tt = tables.timing_table(m, ["paper-s1"], ["lpv-mpc", "ertf"])
    assert "attitude tube containment" in tt and "| 0.995 | 1 | 3 | attitude 2, arm 1 |" in tt
    assert "| 0.4 / 0.9 / 2 |" in tt and "| 55 |" in tt


def _record(n=3, K=200, tube=True) -> Record:
    from aeromanip.experiment.records import RunMeta

    b = RecordBuilder(K, n)
    t = np.arange(K) * 0.025
    sig = {k: v.copy() for k, v in b.buf.items()}
    sig["t"] = t
    for k in ("state.pos", "ref.pos", "state.euler", "target.euler", "state.omega", "reaction.force"):
        sig[k] = np.column_stack([np.sin(t + i) for i in range(3)])
    for k in ("state.q", "ref.q", "state.dq"):
        sig[k] = np.column_stack([np.cos(t + i) for i in range(n)])
    sig["applied.f_z"], sig["applied.tau"], sig["reaction.torque"] = (
        50 + t,
        sig["state.pos"],
        sig["state.pos"],
    )
    if tube:
        for pre, w in (("tube.attitude", 3), ("tube.arm", 2 * n)):
            nom = np.column_stack([np.sin(t + i) for i in range(w)])
            sig[f"{pre}.nominal"], sig[f"{pre}.lo"], sig[f"{pre}.hi"] = nom, nom - 0.1, nom + 0.1
    meta = RunMeta(**{f: None for f in RunMeta.__dataclass_fields__})
    return Record(signals=sig, meta=meta)


def test_figures_draw_tubes_and_say_when_there_are_none(tmp_path):
    recs = {"lpv-mpc": _record(), "geometric": _record(tube=False)}
    for stem, (fn, _, _) in figures.FIGURES.items():
        p = figures.save_png(fn(recs, "paper-s1"), tmp_path / f"{stem}.png")
        assert p.read_bytes()[:8] == PNG_MAGIC
    fig = figures.fig_tube_arm(recs, "paper-s1")
    assert len(fig.axes) == 3 and fig.axes[0].get_title() == "lpv-mpc"  # q̇1..q̇3, tube controllers only
    none = figures.fig_tube_attitude({"geometric": _record(tube=False)}, "paper-s1")
    assert "no tube data" in none.get_suptitle()
    nan = _record()
    nan.signals["tube.attitude.nominal"].setflags(write=True)
    nan.signals["tube.attitude.nominal"][:] = np.nan
    assert "no tube data" in figures.fig_tube_attitude({"lpv-mpc": nan}, "paper-s1").get_suptitle()


def test_readme_block_is_rewritten_from_the_results(quick, tmp_path):
    out, _ = quick
    md = tmp_path / "README.md"
    md.write_text(f"# x\nbefore\n{readme.BEGIN}\nold\n{readme.END}\nafter\n")
    readme.update_readme(out, md)
    text = md.read_text()
    assert text.startswith("# x\nbefore\n") and text.endswith(f"{readme.END}\nafter\n") and "old" not in text
    assert "| x (m·s) |" in text and "Controllers included: `" in text
    # The study's own figures always; the frontier figure where the study ran nmpc (the quick one does not).
    shown = [name for name in readme.README_FIGURES if (out / "figures" / name).is_file()]
    assert set(shown) >= {"paper-s1-path3d.png", "paper-s1-attitude.png"}
    for name in readme.README_FIGURES:
        assert (f"](docs/figures/{name})" in text) == (name in shown), name
    for name in shown:
        assert (tmp_path / "docs" / "figures" / name).read_bytes()[:8] == PNG_MAGIC
    with pytest.raises(ValueError, match="results:begin"):
        readme.replace_block("no markers", "x")


def test_interrupt_stops_the_study_and_is_not_resumed(tmp_path):
    def ctrl_c(t, duration):  # the runner turns Ctrl-C during a run into an INTERRUPTED record
        raise KeyboardInterrupt

    opts = report.ReproduceOptions(out=tmp_path, controllers=("geometric",), duration=1.0)
    res = report.reproduce(opts, log=lambda s: None, progress=ctrl_c)
    assert res.interrupted and not res.ok and len(res.outcomes) == 1  # paper-s2 was not started
    assert res.outcomes[0].metrics["status"] == "INTERRUPTED"
    assert "**Interrupted**" in res.report.read_text()
    key = res.outcomes[0].metrics["run_key"]
    assert not report.is_current(tmp_path / "paper-s1" / "geometric", key)
    log: list[str] = []
    res = report.reproduce(
        report.ReproduceOptions(out=tmp_path, controllers=("geometric",), duration=1.0, resume=True),
        log=log.append,
    )
    assert res.ok and sum("running 1 s" in ln for ln in log) == 2
