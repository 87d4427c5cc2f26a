"""``PruneScheduler`` on its own: what the knowledge bases rely on beyond the API tests
(tests/api/test_api_prune_decisions.py has the start-up, shutdown and re-check cases)."""

from __future__ import annotations

import threading
from collections.abc import Callable

import pytest

from service.runtime.pruning import PruneScheduler, PruneTask


def task(
    name: str, run: Callable[[], None] = lambda: None, dropped: list[str] | None = None
) -> PruneTask:
    told = [] if dropped is None else dropped
    return PruneTask(name, run, lambda: told.append(name))


def test_a_task_that_raises_does_not_stop_the_next(caplog: pytest.LogCaptureFixture) -> None:
    pruner = PruneScheduler(1)
    ran = threading.Event()

    def boom() -> None:
        raise RuntimeError("a bug")

    with pruner.held():  # both queued before the worker starts
        assert pruner.submit(task("k/w0", boom))
        assert pruner.submit(task("k/w1", ran.set))
    assert ran.wait(60)
    assert "prune decision k/w0 failed" in caplog.text


def test_held_queues_without_starting_and_stop_drops_the_queue() -> None:
    pruner = PruneScheduler(2)
    dropped: list[str] = []
    with pruner.held():
        for world in range(3):
            assert pruner.submit(task(f"k/w{world}", dropped=dropped))
        assert (pruner.running, pruner.queued) == (0, 3)
        assert pruner.stop(timeout=0)
    assert dropped == ["k/w0", "k/w1", "k/w2"]
    assert not pruner.submit(task("k/w3", dropped=dropped))  # nothing queued while stopping
    assert (pruner.queued, pruner.peak) == (0, 0)
    pruner.resume()
    done = threading.Event()
    assert pruner.submit(task("k/w4", done.set))
    assert done.wait(60)


def test_the_limit_is_at_least_one() -> None:
    with pytest.raises(ValueError, match="limit must be >= 1"):
        PruneScheduler(0)
