"""Progress for output that is not a terminal: a progress bar's interface as plain lines.

The demo (:mod:`sim_client.training.demo`, on stdout) and ``baselines``
(:mod:`sim_client.comparison`, on stderr, where its bar would be: stdout is its table) show a
tqdm bar on a terminal and these lines in a log or a pipe, where a bar redrawn with carriage
returns is noise and no output at all says nothing for minutes.
"""

from __future__ import annotations

import time
from collections.abc import Callable


def one_line(text: str) -> str:
    """``text`` with its line breaks (any :meth:`str.splitlines` boundary) as spaces: a
    progress line's or bar's postfix naming an arena whose name holds one stays one line.

    >>> one_line("walls\\nof\\r\\nglass")
    'walls of glass'
    """
    return " ".join(text.splitlines())


class LineProgress:
    """A progress bar's interface (tqdm's ``update``, ``set_postfix_str``, ``refresh``,
    ``close``, and a context manager) as lines given to ``say``, one at most every ``every``
    seconds and one at the end. The end says ``done``, or ``stopped`` for a phase that failed
    or was interrupted (left by an exception, or closed with ``stopped=True``).

    >>> p = LineProgress(3, "evaluation", every=0.0, say=print)
    >>> p.update(1)
    evaluation: 1/3 runs
    >>> p.set_postfix_str("Bug2 in eval_open")
    >>> p.update(1)
    evaluation: 2/3 runs (last: Bug2 in eval_open)
    >>> p.total = p.n
    >>> p.close()
    evaluation: 2/2 runs, done
    >>> LineProgress(3, "baselines", say=print).close(stopped=True)
    baselines: 0/3 runs, stopped
    """

    def __init__(
        self, total: int, desc: str, every: float = 30.0, *, say: Callable[[str], None]
    ) -> None:
        self.total, self.n, self.desc, self.every = total, 0, desc, every
        self.say = say
        self._last = time.monotonic()
        self._postfix = ""
        self._closed = False

    def update(self, n: int = 1) -> None:
        self.n += n
        if time.monotonic() - self._last >= self.every:
            self._last = time.monotonic()
            self.say(f"{self.desc}: {self.n}/{self.total} runs{self._postfix}")

    def set_postfix_str(self, text: str) -> None:
        self._postfix = f" (last: {one_line(text)})"

    def refresh(self) -> None:
        pass

    def close(self, stopped: bool = False) -> None:
        """The last line (once): ``done``, or ``stopped`` when the phase did not finish."""
        if self._closed:
            return
        self._closed = True
        self.say(f"{self.desc}: {self.n}/{self.total} runs, {'stopped' if stopped else 'done'}")

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        self.close(stopped=exc_type is not None)
