"""A server process of ``formation serve --workers N`` exits when its supervisor dies.

uvicorn's supervisor starts the N server processes; SIGKILL of the supervisor left them running
and serving the port. ``formation serve`` names itself in :data:`SUPERVISOR_ENV` for its workers,
and each worker asks the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``, Linux),
or else watches its parent from a thread; SIGTERM is then the usual graceful shutdown, bounded by
``FORMATION_SHUTDOWN_GRACE_S``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
import signal
import sys
import threading

log = logging.getLogger(__name__)

SUPERVISOR_ENV = "FORMATION_SUPERVISOR_PID"
PR_SET_PDEATHSIG = 1
#: How often the fallback thread looks at its parent (s).
WATCH_S = 0.5


def _set_parent_death_signal(sig: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return int(libc.prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    stop = threading.Event()
    while not stop.wait(WATCH_S):
        if os.getppid() != parent:
            os.kill(os.getpid(), signal.SIGTERM)
            return


def exit_with_supervisor() -> bool:
    """If this process is a worker of a ``formation serve`` supervisor, arrange for SIGTERM when
    the supervisor dies (at once if it already has); True if it is such a worker."""
    raw = os.environ.get(SUPERVISOR_ENV, "")
    if not raw.isdigit() or int(raw) == os.getpid():
        return False
    supervisor = int(raw)
    if not _set_parent_death_signal(signal.SIGTERM):
        threading.Thread(
            target=_watch, args=(supervisor,), name="supervisor-watch", daemon=True
        ).start()
    if os.getppid() != supervisor:  # it died before the signal was asked for
        log.warning("the supervisor (pid %d) is gone; stopping", supervisor)
        os.kill(os.getpid(), signal.SIGTERM)
    return True


__all__ = ["SUPERVISOR_ENV", "exit_with_supervisor"]
