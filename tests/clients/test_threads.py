"""One ``FDTClient`` shared by threads (docs/client.md, "Blocking"): each call is its own
exchange, the connections are httpx's (thread-safe) and the ETag cache is locked."""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest

from tests.clients.test_contract import LiveService, _live


@pytest.fixture
def live(sqlite_url: str, blocking: Any) -> Iterator[LiveService]:
    yield from _live("sync", sqlite_url, blocking)


def test_threads_share_one_blocking_client(live: LiveService) -> None:
    fdt = live.client()

    def robot(n: int) -> int:
        percept = {"sensors": [0] * 6, "goal_angle": -90.0 + 20.0 * n, "robot_id": f"r{n}"}
        fdt.decide(percept)
        return fdt.learn({"percept": percept, "action": "TSL", "useful": True}).version

    def reader(_: int) -> tuple[str, str]:
        return fdt.rules(0), fdt.rules(0)  # revalidated, by this thread or another

    with ThreadPoolExecutor(max_workers=6) as pool:
        versions = list(pool.map(robot, range(6)))
        reads = list(pool.map(reader, range(6)))

    assert sorted(versions) == list(range(1, 7))
    assert len({text for pair in reads for text in pair}) == 1
    assert "TSL" in reads[0][0]
    assert fdt.worlds().worlds[0].examples == 6
    assert 304 in live.statuses
