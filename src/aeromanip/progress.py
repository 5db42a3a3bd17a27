"""Progress of one-off work (deriving the model, designing tubes): a hook the library calls, the CLI shows.

Library code announces slow set-up work without knowing who listens::

    from aeromanip import progress

    with progress.step("designing the attitude tube"):
        ...                                  # listeners get "designing the attitude tube ..." now
                                             # and "designing the attitude tube ... 4.1 s" at the end
    progress.note("deriving the model for this UAM (first use, cached)")

By default nothing is shown (a library must not print). A front end installs a listener with
:func:`listen` (a context manager) or :func:`set_listener`; the command line prints each message as one
line on stderr. Listeners receive :class:`ProgressEvent` objects.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

__all__ = ["ProgressEvent", "Listener", "note", "step", "listen", "set_listener"]


@dataclass(frozen=True)
class ProgressEvent:
    """One progress message.

    Attributes
    ----------
    what : the work, e.g. "designing the attitude tube".
    elapsed_s : None when the work starts (or for a plain note); its wall time, s, when it ends.
    """

    what: str
    elapsed_s: float | None = None

    def __str__(self) -> str:
        return f"{self.what} ..." if self.elapsed_s is None else f"{self.what} ... {self.elapsed_s:.1f} s"


Listener = Callable[[ProgressEvent], None]

_lock = threading.Lock()
_listener: Listener | None = None


def set_listener(listener: Listener | None) -> Listener | None:
    """Install ``listener`` (None: silence); returns the previous one."""
    global _listener
    with _lock:
        previous, _listener = _listener, listener
    return previous


@contextlib.contextmanager
def listen(listener: Listener | None) -> Iterator[None]:
    """Install ``listener`` for the duration of the block, then restore the previous one."""
    previous = set_listener(listener)
    try:
        yield
    finally:
        set_listener(previous)


def _emit(event: ProgressEvent) -> None:
    listener = _listener
    if listener is not None:
        listener(event)


def note(what: str) -> None:
    """Announce a piece of work (no timing)."""
    _emit(ProgressEvent(what))


@contextlib.contextmanager
def step(what: str) -> Iterator[None]:
    """Announce ``what`` now and its wall time when the block ends (also when it raises)."""
    _emit(ProgressEvent(what))
    t0 = time.perf_counter()
    try:
        yield
    finally:
        _emit(ProgressEvent(what, time.perf_counter() - t0))
