"""Clean ends on SIGTERM and SIGINT (Ctrl-C), for runs that a batch scheduler, ``timeout``
or a user stops.

Inside :func:`stop_on_signals` the first SIGTERM or SIGINT raises :class:`Interrupted` (a
``KeyboardInterrupt``) in the main thread; when it arrives during the hook's step the
exception waits for the end of that step (:func:`step_guard`), so a step is never half
logged. The run's ``finally`` then closes the hook: the log's last chunk, ``faults.csv``
and a ``run.json`` that says ``finished: false``, ``interrupted: "SIGTERM"`` and the time
actually simulated. The command line exits with 128 + the signal's number (130, 143), as
shells report a process ended by that signal. A second signal ends the process at once,
by that signal itself (the parent sees it killed by SIGTERM / SIGINT).

The command line installs the handlers for ``cosim`` and ``sweep`` (so batch runs, which
are ``cosim`` processes, have them too). A user's script opts in, as its handlers are its
own business::

    with stop_on_signals(exit=True):   # SIGTERM: exit 143 with every file closed
        for _ in range(steps):
            libsumo.simulationStep()

Without it, Ctrl-C still raises Python's KeyboardInterrupt and the hook, closed at exit,
says ``interrupted: "SIGINT"``; SIGTERM kills Python at once, as ``kill -9`` would
(run.json stays ``finished: false``, the log loses its last chunk).
"""
from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)

_received: str | None = None  # the first signal caught in the current block, e.g. "SIGTERM"
_caught = 0  # signals caught (first ones) since the process began: hooks compare marks
_deferring = 0  # > 0 while a step runs: the exception waits for its end
_pending = False


class Interrupted(KeyboardInterrupt):
    """Raised by the first SIGTERM / SIGINT inside :func:`stop_on_signals`."""

    def __init__(self, name: str):
        super().__init__(name)
        self.signal = name
        self.exit_code = 128 + int(getattr(signal, name))


def mark() -> int:
    """A mark to ask :func:`received_since` about later (a hook takes one when made)."""
    return _caught


def received_since(since: int) -> str | None:
    """The name of the signal that stopped the run ("SIGTERM", "SIGINT") if one was
    caught after ``since`` (a :func:`mark`), else None."""
    return _received if _caught > since else None


def ctrl_c_behind(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C in disguise: a KeyboardInterrupt raised while a compiled
    (numba) or C function was calling back into Python surfaces as a ``SystemError``
    ("returned a result with an exception set") whose context is the KeyboardInterrupt."""
    e, hops = exc, 0
    while isinstance(e, SystemError) and hops < 8:
        e, hops = e.__context__, hops + 1
        if isinstance(e, KeyboardInterrupt):
            return True
    return False


def ended_by(exc: BaseException) -> str:
    """What to write into run.json's ``interrupted`` for an exception that ended a run:
    the signal's name, or the exception's type."""
    if isinstance(exc, Interrupted):
        return exc.signal
    if isinstance(exc, KeyboardInterrupt) or ctrl_c_behind(exc):
        return "SIGINT"  # Python's own Ctrl-C
    return type(exc).__name__


def _handler(signum, frame) -> None:
    global _received, _pending, _caught
    name = signal.Signals(signum).name
    if _received is not None:  # the second: at once, by the signal itself
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    _received = name
    _caught += 1
    if _deferring:
        _pending = True
        return
    raise Interrupted(name)


@contextmanager
def stop_on_signals(signals=SIGNALS, exit: bool = False):
    """SIGTERM / SIGINT end the run cleanly inside this block (see the module); the
    handlers that were there before come back at its end. ``exit``: a signal ends the
    process (SystemExit with 128 + its number, after the ``finally`` blocks and the hook's
    close at exit) instead of raising :class:`Interrupted` out of the block. Outside the
    main thread (where Python allows no handlers) it changes nothing."""
    global _received, _pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received, _pending = None, False
    previous = {s: signal.signal(s, _handler) for s in signals}
    try:
        yield
    except Interrupted as exc:
        if exit:
            raise SystemExit(exc.exit_code) from None
        raise
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class _StepGuard:
    """``with step_guard:`` a signal caught inside raises at the end of the block (unless
    the block raises anyway). Cheap: two counter updates per step."""

    def __enter__(self):
        global _deferring
        _deferring += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        global _deferring, _pending
        _deferring -= 1
        if _pending and not _deferring:
            _pending = False
            if exc_type is None:
                raise Interrupted(_received)


step_guard = _StepGuard()
