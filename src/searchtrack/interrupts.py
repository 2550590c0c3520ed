"""SIGTERM handled like SIGINT: the work in hand stops cleanly, what is finished is kept.

Python turns SIGINT (Ctrl-C) into :class:`KeyboardInterrupt`; SIGTERM (``kill``, a batch
scheduler's time limit, a container stopping) would end the process on the spot, leaving
worker processes, semaphores and the sweep's invocation log behind. Within
:func:`sigterm_as_interrupt` it raises :class:`Terminated` instead, a ``KeyboardInterrupt``, so
every clean-up path written for Ctrl-C runs for it too. The command line then exits with
128 + the signal number: 130 for SIGINT, 143 for SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (raised in the main thread, like ``KeyboardInterrupt`` for SIGINT)."""

    signal_name = "SIGTERM"
    exit_code = 128 + signal.SIGTERM


def signal_name(exc: BaseException) -> str:
    """The signal behind an interruption: ``SIGTERM`` for :class:`Terminated`, else
    ``SIGINT``."""
    return getattr(exc, "signal_name", "SIGINT")


def exit_code(exc: BaseException) -> int:
    """Exit code of an interrupted command: 128 + the signal number (130 for SIGINT)."""
    return int(getattr(exc, "exit_code", 128 + signal.SIGINT))


@dataclass
class Caught:
    """What :func:`sigterm_as_interrupt` saw: whether SIGTERM arrived in its block."""

    terminated: bool = False


@contextmanager
def sigterm_as_interrupt() -> Iterator[Caught]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread; the value
    yielded records that it did (for callers whose framework turns every interruption into
    one exit code, as Typer does with 130).

    Nothing changes outside the main thread (signals are delivered only there) or when
    SIGTERM already has a handler of its own (an enclosing block, or an embedding program's);
    the previous handler is restored on the way out.
    """
    caught = Caught()
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is not signal.SIG_DFL:
        yield caught
        return

    def terminated(signum: int, frame: object) -> None:
        caught.terminated = True
        raise Terminated()

    signal.signal(signal.SIGTERM, terminated)
    try:
        yield caught
    finally:
        signal.signal(signal.SIGTERM, previous)
