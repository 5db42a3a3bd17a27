"""The results table: one row per run, every axis value and every metric of its ``metrics.json`` flattened.

Columns: ``run_id, controller, scenario, point, seed, random, mismatch, status, message``, then one column
per axis (``axis:<key>``; a ``uniform`` axis over ``*`` gives ``axis:<key>.<i>`` per element; a list value
of a grid axis is its JSON text), then the metrics with dotted names (``iae.x``, ``timing.control_step_ms.
median``, ...) and the task's timings (``time:setup_s``, ``time:build_s``, ``time:loop_s``, ``time:run_s``,
``time:encode_s``, ``time:task_s``). A metric added to ``metrics.json`` later appears as a column without
a change here. Written as ``results.parquet`` (pyarrow) and ``results.csv``, atomically, rows in the
campaign's run order.
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["flatten", "run_row", "load_rows", "write_table", "TIMING_COLUMNS", "METRIC_SKIP"]

#: Columns that hold wall-clock timings (the only ones that differ between repeated campaigns).
TIMING_COLUMNS = ("time:", "timing.")

#: Keys of ``metrics.json`` that repeat a row's identity columns.
METRIC_SKIP = frozenset({"status", "scenario", "controller"})


def flatten(doc: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables to dotted keys; lists of numbers to ``key.i``; other lists to their JSON text.

    Parameters
    ----------
    doc : Mapping of str to object
        Nested document (e.g. a run's ``metrics.json``).
    prefix : str, optional
        Text put before every key (``"parent."`` for a nested table).

    Returns
    -------
    dict of str to object
        Flat row: dotted key -> value (numbers in lists as float).
    """
    out: dict[str, Any] = {}
    for k, v in doc.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out |= flatten(v, f"{key}.")
        elif isinstance(v, (list, tuple)):
            if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
                out |= {f"{key}.{i}": float(x) for i, x in enumerate(v)}
            else:
                out[key] = json.dumps(v)
        else:
            out[key] = v
    return out


def _axis_columns(values: Mapping[str, Any], random_keys: set[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in values.items():
        if isinstance(v, list) and k in random_keys:
            out |= {f"axis:{k}.{i}": float(x) for i, x in enumerate(v)}
        elif isinstance(v, (list, dict)):
            out[f"axis:{k}"] = json.dumps(v)
        else:
            out[f"axis:{k}"] = v
    return out


def run_row(folder: Path) -> dict[str, Any]:
    """The row of one run folder (``run.json`` and, when present, ``metrics.json``).

    Parameters
    ----------
    folder : Path
        The run folder, ``out/runs/<id>``.

    Returns
    -------
    dict of str to object
        Column -> value: the run's identity and status, its axis values (``axis:<key>``), its flattened
        metrics and its timings (``time:<name>``, s).
    """
    run = json.loads((folder / "run.json").read_text())
    row: dict[str, Any] = {
        k: run[k]
        for k in ("run_id", "controller", "scenario", "point", "seed", "random", "mismatch", "status")
    }
    row["message"] = run.get("message", "")
    random_keys = set(run.get("random_axes", ()))
    row |= _axis_columns(run["axis_values"], random_keys)
    metrics = folder / "metrics.json"
    if metrics.is_file():
        m = json.loads(metrics.read_text())
        row |= flatten({k: v for k, v in m.items() if k not in METRIC_SKIP})
    for k in ("setup_s", "build_s", "loop_s", "run_s", "encode_s", "task_s"):
        if k in run:
            row[f"time:{k}"] = run[k]
    return row


def load_rows(out: Path, run_ids: Sequence[str]) -> list[dict[str, Any]]:
    """Rows of the run folders of ``run_ids`` present under ``out/runs``, in that order.

    Parameters
    ----------
    out : Path
        The campaign's output folder.
    run_ids : sequence of str
        Run ids; those without a folder holding ``run.json`` are left out.

    Returns
    -------
    list of dict
        One row per present run (see :func:`run_row`).
    """
    rows = []
    for rid in run_ids:
        folder = out / "runs" / rid
        if (folder / "run.json").is_file():
            rows.append(run_row(folder))
    return rows


def write_table(out: Path, run_ids: Sequence[str]) -> Path:
    """Write ``out/results.parquet`` and ``out/results.csv``.

    Parameters
    ----------
    out : Path
        The campaign's output folder.
    run_ids : sequence of str
        Run ids, in row order; runs without a folder are left out.

    Returns
    -------
    Path
        The Parquet file's path.
    """
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    from aeromanip.experiment.records import write_atomic

    rows = load_rows(out, run_ids)
    columns: dict[str, None] = {}
    for r in rows:
        columns |= dict.fromkeys(r)
    table = pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in rows])
    buf = io.BytesIO()
    pq.write_table(table, buf)
    path = out / "results.parquet"
    write_atomic(path, buf.getvalue())
    buf = io.BytesIO()
    pcsv.write_csv(table, buf)
    write_atomic(out / "results.csv", buf.getvalue())
    return path
