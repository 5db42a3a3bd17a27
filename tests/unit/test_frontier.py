"""The compute/accuracy frontier of the report (reporting/frontier.py)."""

from __future__ import annotations

import json

import pytest

from aeromanip import load_config
from aeromanip.reporting import frontier as fr
from aeromanip.reporting.frontier import Frontier, FrontierPoint


def _p(controller, step, err, horizon=None, iterations=None, status="COMPLETE", p99=None):
    return FrontierPoint(controller, horizon, iterations, step, step * 2 if p99 is None else p99, err, status)


def test_task_error_sums_position_and_joints_only():
    # Closed form: 0.1 + 0.2 + 0.3 + 1 + 2 (psi, phi and the None entry are not part of it).
    iae = {"x": 0.1, "y": 0.2, "z": 0.3, "phi": None, "psi": 5.0, "q1": 1.0, "q2": 2.0, "theta": 7.0}
    assert fr.task_error(iae) == pytest.approx(3.6, abs=1e-12)


def test_sentence_lpv_mpc_behind_the_frontier():
    pts = (
        _p("nmpc", 0.5, 1.0, 10, 1),  # faster and better: dominates
        _p("nmpc", 2.0, 0.8, 20, 1),  # better only
        _p("nmpc", 0.2, 9.0, 40, 3, status="DIVERGED"),  # incomplete: not compared
        _p("lpv-mpc", 0.6, 2.0),
    )
    s = fr.where_lpv_mpc_sits(Frontier("paper-s1", 20.0, pts))
    assert "0.60 ms" in s and "task error 2" in s
    assert "of the 2 completed nmpc runs, 1 steps faster and 2 track better, and 1 does both" in s
    assert "nmpc N=10 x1: 0.50 ms" in s and "behind" in s


def test_sentence_lpv_mpc_on_the_frontier():
    pts = (_p("nmpc", 0.9, 1.0, 20, 1), _p("nmpc", 3.0, 0.9, 20, 3), _p("lpv-mpc", 0.3, 2.0))
    s = fr.where_lpv_mpc_sits(Frontier("paper-s1", 20.0, pts))
    # The cheapest better nmpc run takes 0.9 / 0.3 = 3.0x lpv-mpc's step.
    assert "none does both, so lpv-mpc is on the frontier" in s and "(nmpc N=20 x1) takes 3.0x" in s


def test_sentence_without_the_runs_it_needs():
    only_lpv = Frontier(
        "paper-s1", 20.0, (_p("nmpc", 1.0, 1.0, 20, 1, status="DIVERGED"), _p("lpv-mpc", 1, 1))
    )
    assert "No nmpc run completed" in fr.where_lpv_mpc_sits(only_lpv)
    no_lpv = Frontier("paper-s1", 20.0, (_p("nmpc", 1.0, 1.0, 20, 1),))
    assert "lpv-mpc has no completed run" in fr.where_lpv_mpc_sits(no_lpv)


def test_draw_writes_a_png(tmp_path):
    pts = (
        _p("nmpc", 0.9, 1.0, 20, 1),
        _p("nmpc", 3.0, 0.9, 20, 3, status="DIVERGED"),
        _p("nmpc", 0.5, 1.2, 10, 1),
        _p("lpv-mpc", 0.3, 2.0),
    )
    path = fr.draw(Frontier("paper-s1", 20.0, pts), tmp_path / "figures" / fr.FIGURE)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_section_without_nmpc_is_empty_or_a_note(tmp_path):
    cfg = load_config("paper")
    assert fr.study_section(cfg, ["lpv-mpc", "geometric"], {}, tmp_path) == ("", [])
    text, files = fr.study_section(cfg, ["lpv-mpc"], {"nmpc": "not available: no crocoddyl"}, tmp_path)
    assert files == [] and "not drawn: nmpc is not available: no crocoddyl." in text
    assert not (tmp_path / "figures").exists()  # nothing ran, nothing drawn


def test_section_runs_every_point_with_the_measured_delay(tmp_path, monkeypatch):
    pytest.importorskip("crocoddyl")
    # A short window and a small grid: one nmpc point and one cascade, both run to the end of the window.
    monkeypatch.setattr(fr, "HORIZONS", (10,))
    monkeypatch.setattr(fr, "ITERATIONS", (1,))
    monkeypatch.setattr(fr, "CASCADES", ("geometric",))
    import aeromanip.experiment as experiment

    seen = []
    real_run = experiment.run

    def spy(scenario, controller, cfg, **kw):
        seen.append((controller.name, cfg.sim.compute_delay, kw["duration"]))
        return real_run(scenario, controller, cfg, **kw)

    monkeypatch.setattr(experiment, "run", spy)
    cfg = load_config("paper")
    text, files = fr.study_section(cfg, ["nmpc", "geometric"], {}, tmp_path, window_s=0.5)
    doc = json.loads((tmp_path / "frontier.json").read_text())
    assert seen == [("nmpc", "measured", 0.5), ("geometric", "measured", 0.5)]
    assert doc["compute_delay"] == "measured" and doc["window_s"] == 0.5
    assert [p["controller"] for p in doc["points"]] == ["nmpc", "geometric"]
    assert all(p["status"] == "COMPLETE" and p["step_median_ms"] > 0 for p in doc["points"])
    assert all(p["step_p99_ms"] >= p["step_median_ms"] for p in doc["points"])
    assert files == [tmp_path / "figures" / fr.FIGURE] and files[0].is_file()
    assert "| nmpc N=10 x1 |" in text and "| geometric |" in text
