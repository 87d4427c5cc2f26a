"""Run a module as a child that dies with its parent: ``python -m sim_client.training.child_guard
PARENT_PID MODULE [ARGS…]``.

On Linux the child asks the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so a
demo killed with SIGKILL (no handler can run) does not leave its service running on loopback;
then it runs ``MODULE`` as ``python -m MODULE ARGS…`` would, in this same process. Setting it
here, after ``exec``, avoids ``Popen(preexec_fn=…)``, which is unsafe in a process with threads.
Elsewhere the module just runs. The signal follows the parent *thread* that started the child:
start it from a thread that lives as long as the child should.
"""

from __future__ import annotations

import ctypes
import os
import runpy
import signal
import sys
from collections.abc import Sequence

PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> bool:
    """Ask for SIGTERM when the parent dies (Linux only; a failed request is no error: the
    child then merely lacks the guard). False when the parent is gone already: it died
    before the request, which then never fires."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    return os.getppid() == parent


def main(argv: Sequence[str]) -> None:
    parent, module, *rest = argv
    if not die_with_parent(int(parent)):
        raise SystemExit(f"child_guard: parent {parent} is gone; not starting {module}")
    sys.argv = [module, *rest]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main(sys.argv[1:])
