"""Benchmark of replaying a run into video (``aeromanip render``): a 40 s paper-s1 run, 640 x 480, 30 fps.

Runs the closed loop once (geometric controller, 40 s) unless ``--run`` names a run folder, then renders
it with the default options (no shadows, reflections or multisampling) and, with ``--variants``, with
each of them switched on over the first ``--variant-seconds`` simulated seconds. Prints JSON:

  backend                 MUJOCO_GL used
  frames, video_s         frames written and the video's length (frames / fps), s
  wall_s, cpu_s           wall and CPU time of the whole render (model, frames, encoding), s
  frame_ms_wall/cpu       per frame, ms
  target_s                the target wall time for this video (60 s on 2 cores)
  load_1min               the machine's 1-minute load average when it started (the renderer is CPU
                          OpenGL where there is no GPU: other processes slow it down)
  variants                {name: frame_ms_wall} of the variants
Usage: python benchmarks/bench_render.py [--run DIR] [--variants] [--variant-seconds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from aeromanip.gl import choose_gl_backend


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", default=None, help="a run folder to render (default: run paper-s1 for 40 s)")
    ap.add_argument("--variants", action="store_true", help="also time shadows, reflections, antialias")
    ap.add_argument("--variant-seconds", type=float, default=5.0)
    args = ap.parse_args()
    backend = choose_gl_backend()  # before mujoco is imported

    from aeromanip.cli import main as cli
    from aeromanip.experiment import load_record
    from aeromanip.reporting.video import VideoOptions, render_video

    with tempfile.TemporaryDirectory(prefix="bench-render-") as tmp:
        run = Path(args.run) if args.run else Path(tmp) / "run"
        if args.run is None:
            argv = ["run", "paper-s1", "--controller", "geometric", "--duration", "40", "--out", str(run)]
            assert cli(argv) == 0
        record = load_record(run)
        load = os.getloadavg()[0]
        c0, w0 = time.process_time(), time.perf_counter()
        res = render_video(record, Path(tmp) / "run.mp4", VideoOptions())
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        out = {
            "backend": backend,
            "frames": res.frames,
            "video_s": round(res.duration_s, 3),
            "wall_s": round(wall, 2),
            "cpu_s": round(cpu, 2),
            "frame_ms_wall": round(1e3 * wall / res.frames, 2),
            "frame_ms_cpu": round(1e3 * cpu / res.frames, 2),
            "target_s": 60.0,
            "load_1min": round(load, 2),
        }
        if args.variants:
            from dataclasses import replace

            from aeromanip.experiment.records import Record

            keep = record.t <= args.variant_seconds + 1e-9
            short = Record({k: v[keep] for k, v in record.signals.items()}, record.meta)
            variants = {}
            for name, kw in (
                ("default", {}),
                ("shadows", {"shadows": True}),
                ("reflections", {"reflections": True}),
                ("antialias", {"antialias": True}),
                ("no_trace", {"trace": False}),
            ):
                r = render_video(short, Path(tmp) / f"{name}.mp4", replace(VideoOptions(), **kw))
                variants[name] = round(1e3 * r.wall_s / r.frames, 2)
            out["variants"] = variants
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
