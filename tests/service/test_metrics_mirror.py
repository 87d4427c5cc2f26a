"""The counters multiprocess mode feeds from counts a process keeps itself
(``service.api.telemetry._Mirror``)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter

from service.api.telemetry import _Mirror


def test_a_mirrored_count_that_starts_again_adds_its_new_count() -> None:
    """Multiprocess mode mirrors counts a process keeps itself into counters (``_Mirror``):
    a count that goes down started again (a new recorder's ``dropped``, a new prune scheduler,
    when the app's lifespan runs again in the process), and all of the new count is added; the
    counter never decreases, and the drops after the restart are not lost."""
    registry = CollectorRegistry()
    mirror = _Mirror(Counter("fdt_test_mirrored", "a mirrored count", registry=registry))
    mirror.set((), 5)
    mirror.set((), 5)
    assert registry.get_sample_value("fdt_test_mirrored_total") == 5
    mirror.set((), 2)  # its owner started again, and counted 2 since
    assert registry.get_sample_value("fdt_test_mirrored_total") == 7
    mirror.set((), 3)
    assert registry.get_sample_value("fdt_test_mirrored_total") == 8
