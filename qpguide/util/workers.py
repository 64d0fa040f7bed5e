"""Worker processes that end with their parent, even a killed one."""

from __future__ import annotations

import os
import sys
import threading
import time

__all__ = ["end_with_parent"]


def _watch_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.5)


def end_with_parent(parent: int) -> None:
    """End this worker process when its parent ``parent`` (a pid) ends, even by a kill:
    ``PR_SET_PDEATHSIG`` on Linux, elsewhere a thread watching ``os.getppid()``. Called by
    a pool's initializer, so that no worker outlives an interrupted run or report."""
    armed = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            armed = libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    if not armed:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                         name="qpguide-parent-watch").start()
