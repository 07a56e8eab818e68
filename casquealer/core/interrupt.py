"""Ctrl-C that stops a computation wherever it lands.

Python runs its SIGINT handler only between bytecodes; inside CasADi (CVODES, a CasADi callback) the
signal is seen by CasADi's own interrupt check, which turns it into a solver failure
("CV_RHSFUNC_FAIL") -- an exception that a study, a Floquet loop or a corrector would catch as a
numerical failure and go on from. :func:`installed` puts a handler in place that records the
request before raising :class:`KeyboardInterrupt`; :func:`check` re-raises it from wherever the
library resumes (every continuation step, every point of a stability loop, every study), so the
request is honoured even when the exception it first raised was swallowed on the way. A
KeyboardInterrupt raised where Python cannot propagate it (a weakref callback or ``__del__`` run by
the garbage collector) is dropped silently instead of printed as "Exception ignored": it is recorded,
and :func:`check` raises it again.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from typing import Iterator

__all__ = ["requested", "check", "installed", "reset"]

_state = {"requested": False}


def requested() -> bool:
    """Whether an interrupt was requested (Ctrl-C) since :func:`reset`."""
    return _state["requested"]


def reset() -> None:
    _state["requested"] = False


def check() -> None:
    """Raise :class:`KeyboardInterrupt` if an interrupt was requested."""
    if _state["requested"]:
        raise KeyboardInterrupt


def _handler(signum, frame):
    _state["requested"] = True
    raise KeyboardInterrupt


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """Within the block, Ctrl-C (SIGINT) is recorded (:func:`requested`) as well as raised; outside
    the main thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _handler)
    previous_hook = sys.unraisablehook

    def unraisable(info) -> None:
        if isinstance(info.exc_value, KeyboardInterrupt) and _state["requested"]:
            return  # recorded: check() raises it where the library resumes
        previous_hook(info)

    sys.unraisablehook = unraisable
    reset()
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        sys.unraisablehook = previous_hook
