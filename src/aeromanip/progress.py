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

    Its text (``str(event)``) is ``"WHAT ..."``, and ``"WHAT ... 4.1 s"`` once the work has ended.

    Attributes
    ----------
    what : str
        The work, e.g. "designing the attitude tube".
    elapsed_s : float or None
        None when the work starts (or for a plain note); its wall time, s, when it ends.
    """

    what: str
    elapsed_s: float | None = None

    def __str__(self) -> str:
        return f"{self.what} ..." if self.elapsed_s is None else f"{self.what} ... {self.elapsed_s:.1f} s"


Listener = Callable[[ProgressEvent], None]

_lock = threading.Lock()
_listener: Listener | None = None


def set_listener(listener: Listener | None) -> Listener | None:
    """Install ``listener`` for every later message.

    Parameters
    ----------
    listener : callable or None
        Called with each :class:`ProgressEvent`; None: silence.

    Returns
    -------
    callable or None
        The listener installed before.
    """
    global _listener
    with _lock:
        previous, _listener = _listener, listener
    return previous


@contextlib.contextmanager
def listen(listener: Listener | None) -> Iterator[None]:
    """Install ``listener`` for the duration of the block, then restore the previous one.

    Parameters
    ----------
    listener : callable or None
        Called with each :class:`ProgressEvent` inside the block; None: silence.

    Yields
    ------
    None
        Control, with the listener installed (restored also when the block raises).
    """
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
    """Announce a piece of work (no timing).

    Parameters
    ----------
    what : str
        The work, e.g. "deriving the model for this UAM (first use, cached)".
    """
    _emit(ProgressEvent(what))


@contextlib.contextmanager
def step(what: str) -> Iterator[None]:
    """Announce ``what`` now and its wall time when the block ends (also when it raises).

    Parameters
    ----------
    what : str
        The work, e.g. "designing the attitude tube".

    Yields
    ------
    None
        Control, between the two announcements.
    """
    _emit(ProgressEvent(what))
    t0 = time.perf_counter()
    try:
        yield
    finally:
        _emit(ProgressEvent(what, time.perf_counter() - t0))
