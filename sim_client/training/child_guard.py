"""Run a module as a child that dies with its parent: ``python -m sim_client.training.child_guard
PARENT_PID MODULE [ARGS…]``, or any program: ``… PARENT_PID --exec PROGRAM [ARGS…]``.

On Linux the child asks the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so a
demo killed with SIGKILL (no handler can run) does not leave its service running on loopback;
then it runs ``MODULE`` as ``python -m MODULE ARGS…`` would, in this same process, or, with
``--exec``, replaces itself by ``PROGRAM`` (same pid; the kernel keeps the request across
``execve``). Setting it here, after ``exec``, avoids ``Popen(preexec_fn=…)``, which is unsafe in
a process with threads. Elsewhere the module or program just runs. The signal follows the
parent *thread* that started the child: start it from a thread that lives as long as the child
should.
"""

from __future__ import annotations

import ctypes
import os
import runpy
import signal
import sys
from collections.abc import Sequence

PR_SET_PDEATHSIG = 1
EXEC = "--exec"
"""In place of ``MODULE``: run the program that follows (``sweep`` guards its demos so)."""


def die_with_parent(parent: int) -> bool:
    """Ask for SIGTERM when the parent dies (Linux only; a failed request is no error: the
    child then merely lacks the guard). False when the parent is gone already: it died
    before the request, which then never fires."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    return os.getppid() == parent


def guarded(command: Sequence[str], parent: int | None = None) -> list[str]:
    """``command`` run through this module, so that it dies with ``parent`` (this process).

    >>> guarded(["prog", "-x"], parent=7)[1:]
    ['-m', 'sim_client.training.child_guard', '7', '--exec', 'prog', '-x']
    """
    pid = os.getpid() if parent is None else parent
    return [sys.executable, "-m", "sim_client.training.child_guard", str(pid), EXEC, *command]


def main(argv: Sequence[str]) -> None:
    parent, module, *rest = argv
    if not die_with_parent(int(parent)):
        what = rest[0] if module == EXEC and rest else module
        raise SystemExit(f"child_guard: parent {parent} is gone; not starting {what}")
    if module == EXEC:
        os.execvp(rest[0], rest)  # never returns
    sys.argv = [module, *rest]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main(sys.argv[1:])
