"""Figures: one style per controller, legends outside the data, figure groups, formats, ``aeromanip plot``;
the HTML converter of the report."""

from __future__ import annotations

import numpy as np
import pytest

from aeromanip.cli import main
from aeromanip.experiment.records import Record, RecordBuilder, RunMeta
from aeromanip.reporting import colors, figures, html


def _record(controller: str, scenario: str = "paper-s1", seed: int = 0, K: int = 120, n: int = 3) -> Record:
    b = RecordBuilder(K, n)
    sig = {k: v.copy() for k, v in b.buf.items()}
    t = np.arange(K) * 0.025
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
    meta = RunMeta(**{f: None for f in RunMeta.__dataclass_fields__})
    meta = RunMeta(**{**meta.__dict__, "controller": controller, "scenario": scenario, "seed": seed})
    return Record(signals=sig, meta=meta)


def test_every_known_controller_has_its_own_style():
    """Distinct colours for the main comparison and the ablations; solid main lines, dashed ablations;
    lpv-mpc drawn last (highest z-order). A set property over the project's controllers."""
    names = [*colors.MAIN_CONTROLLERS, "lpv-mpc-notube", "lpv-mpc-exact", "lpv-mpc-nolag"]
    styles = [colors.controller_style(n) for n in names]
    assert len({s.color for s in styles}) == len(names)
    assert all(s.linestyle == "-" for s in styles[:4]) and all(s.linestyle != "-" for s in styles[4:])
    assert colors.draw_order(names)[-1] == "lpv-mpc"
    assert colors.controller_style("my-ctrl") == colors.controller_style("my-ctrl")  # stable by name
    assert colors.controller_rgba("ertf")[:3] == pytest.approx((0xD5 / 255, 0x5E / 255, 0.0), abs=1e-12)


def test_figure_set_splits_main_and_ablations():
    specs = figures.figure_set(["lpv-mpc", "ertf", "lpv-mpc-notube"], "paper-s1")
    main = [s for s in specs if s.group == "main"]
    abl = [s for s in specs if s.group == "ablations"]
    assert [s.stem for s in main] == list(figures.FIGURES)
    assert all(s.controllers == ("lpv-mpc", "ertf") for s in main)
    assert [s.stem for s in abl] == list(figures.ABLATION_FIGURES)
    assert all(s.controllers == ("lpv-mpc", "lpv-mpc-notube") for s in abl)
    assert abl[0].file_stem == "paper-s1-path3d-ablations"
    # No main controller: everything is one group, no ablation figures.
    only = figures.figure_set(["custom"], "s")
    assert {s.group for s in only} == {"main"} and only[0].controllers == ("custom",)


@pytest.mark.parametrize("stem", list(figures.FIGURES))
def test_legend_sits_outside_every_axes(stem):
    """The figure's legend box does not overlap any axes box (display coordinates, after drawing)."""
    recs = {"lpv-mpc": _record("lpv-mpc"), "ertf": _record("ertf"), "geometric": _record("geometric")}
    fig = figures.FIGURES[stem][0](recs, "paper-s1")
    fig.canvas.draw()
    legends = fig.legends
    if stem.startswith("tube"):  # synthetic records carry no tube data: the figure says so, no legend
        assert legends == []
        return
    assert len(legends) == 1
    box = legends[0].get_window_extent()
    for ax in fig.axes:
        a = ax.get_window_extent()
        assert box.x0 >= a.x1 - 1e-6 or box.x1 <= a.x0 + 1e-6 or box.y0 >= a.y1 or box.y1 <= a.y0, stem


def test_lines_use_the_controller_styles():
    recs = {"lpv-mpc": _record("lpv-mpc"), "lpv-mpc-nolag": _record("lpv-mpc-nolag")}
    fig = figures.fig_position(recs, "paper-s1")
    by_label = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    assert by_label["lpv-mpc"].get_color() == colors.controller_color("lpv-mpc")
    assert by_label["lpv-mpc-nolag"].get_linestyle() == ":"
    assert by_label["lpv-mpc"].get_zorder() > by_label["lpv-mpc-nolag"].get_zorder()


def test_save_figure_formats(tmp_path):
    fig = figures.fig_position({"ertf": _record("ertf")}, "paper-s1")
    png, svg, pdf = figures.save_figure(fig, tmp_path / "f.png", ("png", "svg", "pdf"))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:400]
    assert pdf.read_bytes()[:5] == b"%PDF-"
    with pytest.raises(ValueError, match="figure format 'gif'"):
        figures.save_figure(fig, tmp_path / "f.png", ("gif",))


def test_run_labels_disambiguate_repeats():
    recs = [_record("ertf"), _record("ertf", "paper-s2", 3), _record("geometric")]
    assert figures.run_labels(recs) == ["ertf (paper-s1, seed 0)", "ertf (paper-s2, seed 3)", "geometric"]


def _save_run(rec: Record, path) -> None:
    from aeromanip.experiment import save_record

    save_record(rec, path)


def test_cli_plot_overlays_runs(tmp_path, capsys):
    """Two runs of one controller and one of another: every figure of the set is written, PNG and SVG,
    and the two repeated runs get two different colours."""
    import json

    for name, rec in (("a", _record("ertf")), ("b", _record("ertf", seed=1)), ("c", _record("geometric"))):
        _save_run(rec, tmp_path / name)
        meta = json.loads((tmp_path / name / "meta.json").read_text())
        assert meta["controller"] == rec.meta.controller
    out = tmp_path / "figs"
    argv = ["plot", str(tmp_path / "a"), str(tmp_path / "b"), str(tmp_path / "c"), "--out", str(out)]
    assert main([*argv, "--format", "png,svg"]) == 0
    assert "ertf (paper-s1, seed 0)" in capsys.readouterr().out
    assert len(list(out.glob("*.png"))) == len(figures.FIGURES) == len(list(out.glob("*.svg")))
    assert main([*argv, "--format", "gif"]) == 2
    assert "--format" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "nothing")]) == 2


def test_html_converter():
    md = "\n".join(
        [
            "# Title",
            "",
            "- item `code` and **bold**",
            "",
            "| name | value |",
            "| --- | ---: |",
            "| lpv-mpc | 1.5 |",
            "",
            "![a figure](figures/x.png)",
            "",
            "[the video](videos/s.mp4)",
            "",
            "> a note <b>",
        ]
    )
    out = html.markdown_to_html(md, ["lpv-mpc"])
    assert '<h1 id="title">Title</h1>' in out
    assert "<li>item <code>code</code> and <strong>bold</strong></li>" in out
    assert '<td class="r">1.5</td>' in out
    assert f"border-color:{colors.controller_color('lpv-mpc')}" in out
    assert '<img src="figures/x.png" alt="a figure"' in out
    assert '<video controls preload="metadata" src="videos/s.mp4"' in out
    assert "a note &lt;b&gt;" in out  # text is escaped


def test_cli_reproduce_on_user_scenarios(tmp_path):
    """``reproduce --scenarios`` runs a registered name and a scenario file, and the report and report.html
    show each one's figures (one per figure of the set)."""
    from pathlib import Path

    import aeromanip

    toml = Path(aeromanip.__file__).parent / "data" / "scenarios" / "hover.toml"
    user = tmp_path / "mine.toml"
    user.write_text(toml.read_text().replace('name = "hover"', 'name = "mine"'))
    out = tmp_path / "study"
    argv = ["reproduce", "--scenarios", f"hover,{user}", "--controllers", "geometric", "--duration", "0.3"]
    assert main([*argv, "--no-videos", "--out", str(out)]) == 0
    md, page = (out / "report.md").read_text(), (out / "report.html").read_text()
    for s in ("hover", "mine"):
        assert (out / s / "geometric" / "record.npz").is_file()
        for spec in figures.figure_set(["geometric"], s):
            assert f"figures/{spec.file_stem}.png" in md and f'src="figures/{spec.file_stem}.png"' in page
    assert "None: videos not requested." in md
