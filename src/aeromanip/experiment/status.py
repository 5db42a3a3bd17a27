"""How a closed-loop run ended."""

from __future__ import annotations

import enum

__all__ = ["ExitStatus"]


class ExitStatus(str, enum.Enum):
    """Exit status of a run (a string enum: it is stored by value in records and JSON).

    COMPLETE : ran for the whole duration.
    DIVERGED : the true state left the divergence limits (position error, tilt or body rate).
    NAN : the true state became non-finite.
    CONTROLLER_ERROR : the controller raised an exception or returned a non-finite command.
    PLANT_ERROR : the plant raised an exception.
    INTERRUPTED : stopped by Ctrl-C, SIGTERM or SIGHUP; the record up to that point is kept.
    """

    COMPLETE = "COMPLETE"
    DIVERGED = "DIVERGED"
    NAN = "NAN"
    CONTROLLER_ERROR = "CONTROLLER_ERROR"
    PLANT_ERROR = "PLANT_ERROR"
    INTERRUPTED = "INTERRUPTED"

    @property
    def ok(self) -> bool:
        """True only for COMPLETE."""
        return self is ExitStatus.COMPLETE

    def __str__(self) -> str:
        return self.value
