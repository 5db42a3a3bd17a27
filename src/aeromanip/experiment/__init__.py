"""Closed-loop experiments: the runner, trajectory records and exit statuses."""

from aeromanip.experiment.records import (
    LOOPS,
    SIGNALS,
    Record,
    RecordBuilder,
    RunMeta,
    load_record,
    save_record,
    write_atomic,
)
from aeromanip.experiment.runner import DivergenceLimits, git_commit, package_versions, run
from aeromanip.experiment.status import ExitStatus
from aeromanip.experiment.stream import RecordFile

__all__ = [
    "run",
    "DivergenceLimits",
    "ExitStatus",
    "Record",
    "RecordFile",
    "RunMeta",
    "RecordBuilder",
    "SIGNALS",
    "LOOPS",
    "save_record",
    "load_record",
    "write_atomic",
    "git_commit",
    "package_versions",
]
