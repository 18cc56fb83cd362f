"""A worker process that dies with the process that started it.

``reproduce`` starts its jobs as processes of their own; when it is killed (``kill -9``
included) they must go too, or a resumed run would race a job of the killed one.
:func:`die_with_parent` asks Linux for SIGKILL when the parent goes
(``prctl(PR_SET_PDEATHSIG)``) and exits at once if it has gone already. Called first
thing in the worker, before the slow imports.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1  # prctl option: the signal this process gets when its parent dies
PARENT_ENV = "SUMO_DNCIMM_PARENT"  # the starting process's pid, set by it in the worker's environment


def die_with_parent(parent_pid: int) -> None:
    """SIGKILL for this process when ``parent_pid`` (its parent) ends; exit now if it has."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)


def follow_parent() -> None:
    """:func:`die_with_parent` for the pid in ``PARENT_ENV``, when the starter set one."""
    parent = os.environ.get(PARENT_ENV)
    if parent:
        die_with_parent(int(parent))
