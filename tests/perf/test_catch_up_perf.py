"""A follower catching a rollback up (``make bench``; docs/api.md, rollback): a log of 2,000
random useful experiences of w3 (``test_rollback_perf.noisy_w3``) written to the store, two
runtimes started on it (two workers on SQLite, two replicas on PostgreSQL, default settings,
no notices and no poll: the catch-ups are timed as called), then A rolls w3 back to version
1,000 (1,000 ``unlearn`` events). Timed: A's rollback; B's ``/learn`` of one w3 experience
(which catches those events up first) while another thread sends w3 ``/decide`` requests to B
(the longest of them printed: they wait for B's lock); then a second rollback on A (to 1,500:
B's learn undone, 500 ``learn`` events again) and B's poll (``registry.sync``); then a third
rollback on A (to 1,000 again: 500 ``unlearn`` events) and, at once on B, four ``/learn``
requests of w3 and the poll, ``/decide`` sent meanwhile: the time until all five are done and
the batch builds of w3 they ran (``KBRuntime._build_apart``: one since the single flight, one
each before). Nothing is asserted about times: the machine is shared.
"""

from __future__ import annotations

import threading
import time
import warnings
from typing import Any

import pytest

from service.app import create_app
from service.core.knowledge import Experience
from service.runtime.kb_state import KBRuntime
from service.settings import Settings
from tests.perf.test_rollback_perf import make_backend, noisy_w3, write_log

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

pytestmark = pytest.mark.perf

EVENTS = 2000


def decide_while(client: TestClient, body: dict[str, object], stop: threading.Event) -> list[float]:
    """``/decide`` times (seconds) until ``stop`` is set, in a thread; the list fills as it runs."""
    times: list[float] = []

    def run() -> None:
        while not stop.is_set():
            began = time.perf_counter()
            client.post("/decide", json=body)
            times.append(time.perf_counter() - began)

    threading.Thread(target=run, daemon=True).start()
    return times


def time_catch_up(url: str) -> None:
    write_log(url, EVENTS)
    settings = Settings(database_url=url, auto_migrate=False, sync_listen=False, sync_interval=3600)
    probe = noisy_w3(EVENTS + 2, seed=0)[-1]
    percept = {"sensors": list(probe.percept.sensors), "goal_angle": probe.percept.goal_angle}
    exp = noisy_w3(1, seed=7)[0]
    fresh = {
        "percept": {"sensors": list(exp.percept.sensors), "goal_angle": exp.percept.goal_angle},
        "action": exp.action,
        "useful": True,
    }
    with (
        TestClient(create_app(settings), raise_server_exceptions=False) as a,
        TestClient(create_app(settings), raise_server_exceptions=False) as b,
    ):
        began = time.perf_counter()
        r = a.post("/worlds/w3/rollback", json={"to_version": EVENTS // 2})
        rolled = time.perf_counter() - began
        assert r.status_code == 200, r.text
        stop = threading.Event()
        decides = decide_while(b, percept, stop)
        time.sleep(0.2)
        began = time.perf_counter()
        learned = b.post("/learn", json=fresh)
        learn_took = time.perf_counter() - began
        time.sleep(0.2)
        stop.set()
        time.sleep(0.1)
        r2 = a.post("/worlds/w3/rollback", json={"to_version": EVENTS * 3 // 4})
        assert r2.status_code == 200, r2.text
        began = time.perf_counter()
        try:
            applied = b.app.state.fdt.registry.sync()  # type: ignore[attr-defined]
            polled = f"{applied} events applied"
        except Exception as exc:
            polled = f"raised {type(exc).__name__}"
        poll_took = time.perf_counter() - began
        r3 = a.post("/worlds/w3/rollback", json={"to_version": EVENTS // 2})
        assert r3.status_code == 200, r3.text
        together = concurrent_catch_ups(b, noisy_w3(4, seed=8), percept)
        a.app.state.fdt.registry.sync()  # type: ignore[attr-defined]  # B's four learns
        same = [c.get("/worlds").json()["worlds"][3]["content_hash"] for c in (a, b)]
    print(
        f"\n{make_backend(url)}: rollback on A {rolled:.2f} s; B's /learn "
        f"{learned.status_code} in {learn_took:.2f} s (/decide on B meanwhile: "
        f"{len(decides)}, longest {max(decides, default=0):.2f} s); B's poll after a second "
        f"rollback: {polled} in {poll_took:.2f} s; after a third, {together}; "
        f"hashes equal: {same[0] == same[1]}"
    )


def concurrent_catch_ups(b: TestClient, fresh: list[Experience], percept: object) -> str:
    """Four ``/learn`` requests (``fresh``, w3) and the poll at once on ``b``, far behind after
    a rollback, ``/decide`` (``percept``) sent meanwhile: what they took and built."""
    builds: list[int] = []
    real = KBRuntime._build_apart

    def counted(self: KBRuntime, sources: Any) -> Any:
        builds.append(len(sources))
        return real(self, sources)

    KBRuntime._build_apart = counted  # type: ignore[method-assign]
    statuses: list[object] = []

    def learn(exp: Experience) -> None:
        body = {
            "percept": {"sensors": list(exp.percept.sensors), "goal_angle": exp.percept.goal_angle},
            "action": exp.action,
            "useful": True,
        }
        statuses.append(b.post("/learn", json=body).status_code)

    def poll() -> None:
        try:
            applied = b.app.state.fdt.registry.sync()  # type: ignore[attr-defined]
            statuses.append(f"poll applied {applied}")  # not a status: 500 read as one
        except Exception as exc:
            statuses.append(f"poll raised {type(exc).__name__}")

    stop = threading.Event()
    decides = decide_while(b, percept, stop)
    time.sleep(0.2)
    threads = [threading.Thread(target=learn, args=(exp,)) for exp in fresh]
    threads.append(threading.Thread(target=poll))
    try:
        began = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        took = time.perf_counter() - began
    finally:
        KBRuntime._build_apart = real  # type: ignore[method-assign]
        stop.set()
    time.sleep(0.1)
    return (
        f"4 /learns and the poll of B at once: {statuses} in {took:.2f} s, {len(builds)} "
        f"batch build(s) (/decide on B meanwhile: {len(decides)}, longest "
        f"{max(decides, default=0):.2f} s)"
    )


def test_catch_up_time_sqlite(sqlite_url: str) -> None:
    time_catch_up(sqlite_url)


@pytest.mark.postgres
def test_catch_up_time_postgres(postgres_url: str) -> None:
    time_catch_up(postgres_url)
