"""SIGINT and SIGTERM end a command the same way: one exception, the wheels stopped, files closed.

Python turns SIGINT into :class:`KeyboardInterrupt` and lets SIGTERM kill the process at once
(no ``finally``, no footer in a Rerun recording, motors left as they were). :func:`handled`
installs one handler for both that raises :class:`Interrupted` (a ``KeyboardInterrupt``, so
every ``finally`` and every Ctrl-C path already written applies) and remembers the signal.

Why remember it: an exception raised by a signal handler is *lost* when the main thread happens
to be running a finaliser (``__del__``, a weakref callback) at that moment; CPython prints
"Exception ignored" and goes on, and a run interrupted at such a moment ran to its end and exited
0. The rig's waits therefore look at :func:`pending` and raise the interruption again (once),
and the CLI exits with the signal's code even when the body of a command returned normally.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

EXIT_SIGINT = 130
EXIT_SIGTERM = 143
"""Exit codes as shells report a death by these signals (128 + signal number)."""
_EXIT_CODES = {int(signal.SIGINT): EXIT_SIGINT, int(signal.SIGTERM): EXIT_SIGTERM}


class Interrupted(KeyboardInterrupt):
    """The command was interrupted by SIGINT (Ctrl-C) or SIGTERM."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """130 for SIGINT, 143 for SIGTERM."""
        return _EXIT_CODES.get(self.signum, EXIT_SIGINT)

    @property
    def reason(self) -> str:
        """``interrupted`` (Ctrl-C) or ``terminated (SIGTERM)``."""
        return "terminated (SIGTERM)" if self.signum == signal.SIGTERM else "interrupted"


class _State:
    signum: int | None = None
    rechecked = False


_state = _State()


def _on_signal(signum: int, frame: FrameType | None) -> None:
    first = _state.signum is None
    if first:
        _state.signum = signum
        raise Interrupted(signum)
    # A second signal while the first one's way out stops the wheels: let the cleanup finish
    # (it is bounded by the command timeouts) rather than abandon it half-way.


def pending() -> Interrupted | None:
    """The interruption received under :func:`handled`, or None."""
    return None if _state.signum is None else Interrupted(_state.signum)


def raise_if_pending() -> None:
    """Raise the interruption again if one was received and not yet re-raised here.

    Called by the rig's waits, so a signal whose exception was swallowed by a finaliser still ends
    the command within one wait. At most once: the way out (stopping the wheels) waits on the rig
    too and must not be interrupted by the same signal.
    """
    if _state.signum is not None and not _state.rechecked:
        _state.rechecked = True
        raise Interrupted(_state.signum)


@contextlib.contextmanager
def handled() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` inside the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[signal.Signals, Any] = {}
    _state.signum, _state.rechecked = None, False
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _on_signal)
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
