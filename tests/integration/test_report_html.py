"""report.html of a quick study, opened in headless Chromium (Debian's ``chromium``, driven by Playwright).

Asserted in the browser: no console errors, every image decoded (natural width > 0), every video loaded
with a duration within 5 % of the one expected from the runs (frames / fps, the frames being the run's
duration times the frame rate), every link to a run's files resolves to an existing file.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

CHROMIUM = "/usr/bin/chromium"
CONTROLLERS = "lpv-mpc,geometric"

pytestmark = pytest.mark.skipif(
    not Path(CHROMIUM).is_file() or shutil.which(CHROMIUM) is None,
    reason="Debian chromium is not installed (apt-get install chromium)",
)


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed (dev extra)")
    from aeromanip.cli import main
    from aeromanip.gl import NO_BACKEND_HINT

    out = tmp_path_factory.mktemp("html") / "study"
    if not os.environ.get("MUJOCO_GL"):
        pytest.skip(NO_BACKEND_HINT)
    code = main(["reproduce", "--quick", "--controllers", CONTROLLERS, "--out", str(out)])
    assert code == 0
    return out


def test_report_html_loads_in_chromium(study):
    import json

    from playwright.sync_api import sync_playwright

    from aeromanip.reporting.report import QUICK_DURATION_S

    summary = json.loads((study / "summary.json").read_text())
    assert set(summary["videos"]) == {"paper-s1", "paper-s2"}
    # Expected video length: frames at k / 30 s for k = 0 .. 30 * 6 (frame_times), i.e. (6 * 30 + 1) / 30 s.
    expected = (QUICK_DURATION_S * 30 + 1) / 30
    errors: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"], headless=True)
        page = browser.new_page()
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto((study / "report.html").as_uri(), wait_until="load")
        images = page.eval_on_selector_all(
            "img", "els => els.map(e => [e.getAttribute('src'), e.naturalWidth])"
        )
        page.wait_for_function(
            "() => [...document.querySelectorAll('video')].every(v => v.readyState >= 1)", timeout=30000
        )
        videos = page.eval_on_selector_all(
            "video", "els => els.map(e => [e.getAttribute('src'), e.duration, e.error && e.error.code])"
        )
        links = page.eval_on_selector_all("a", "els => els.map(e => e.href)")
        browser.close()

    assert errors == []
    assert len(images) == len(summary["figures"]) and images  # one <img> per written figure
    assert [src for src, w in images if not w > 0] == []
    assert len(videos) == 2
    for src, duration, err in videos:
        assert err is None, src
        assert abs(duration - expected) <= 0.05 * expected, (src, duration, expected)  # 5 %
    run_files = [u for u in links if u.endswith(("record.npz", "meta.json", "metrics.json"))]
    # 2 scenarios x 2 controllers x 3 files in the run table, plus the timing table's metrics links.
    assert len(set(run_files)) == 2 * 2 * 3
    for u in run_files:
        path = Path(unquote(urlparse(u).path))
        assert path.is_file() and path.stat().st_size > 0, u
