"""Concurrency: 16 clients deciding and learning on the same world against two uvicorn workers
sharing one store (a SQLite file, or a PostgreSQL database): no 5xx, no lost or duplicated
experience, final version = learned, and both workers hold the same tree (content hash, rules
text) as a batch rebuild of the log.

Each worker learns half the experiences and applies the other half from the log (catch-up), so a
catch-up that applied an event other than as it was learned (a review planted one applying
replayed events with the opposite ``useful``) leaves the workers' trees apart: the versions
alone, all this test compared before, did not show it.
"""

from __future__ import annotations

import http.client
import json
import os
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import create_engine, text

from service.core.knowledge import KBConfig, KnowledgeBase
from service.runtime.kb_state import rebuild_from_log
from service.settings import Settings
from service.store import events
from service.store.db import Database

CLIENTS = 16
ROUNDS = 8


def client_loop(url: str, who: int, answers: list[Any], failures: list[str]) -> None:
    with httpx.Client(base_url=url, timeout=60.0) as client:
        for i in range(ROUNDS):
            angle = (who * 37 + i * 11) % 340 - 170.0
            d = client.post("/decide", json={"sensors": [0] * 6, "goal_angle": angle})
            if d.status_code != 200:
                failures.append(f"decide {d.status_code}: {d.text}")
                continue
            body = {
                "percept": {"sensors": [0] * 6, "goal_angle": angle},
                "action": angle / 2,
                "useful": i % 3 != 0,
                "idempotency_key": f"c{who}-{i}",
            }
            r = client.post("/learn", json=body)
            if r.status_code != 200:
                failures.append(f"learn {r.status_code}: {r.text}")
                continue
            answers.append(r.json())


def worker_pids(parent: int) -> set[int]:
    """The pids of uvicorn's workers, the child processes of ``parent`` started by
    multiprocessing's ``spawn_main`` (not its resource tracker), from ``/proc``."""
    pids = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                stat = f.read()
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmdline = f.read()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and b"spawn_main" in cmdline:
            pids.add(int(entry))
    return pids


def answering_pid(server_port: int, client_port: int, pids: set[int]) -> int | None:
    """Which of ``pids`` holds the server end of the loopback connection from ``client_port``
    (``/proc/net/tcp``: its socket inode, then the process with that inode among its fds)."""
    inode = None
    want_local, want_remote = f"0100007F:{server_port:04X}", f"0100007F:{client_port:04X}"
    with open("/proc/net/tcp") as f:
        for line in f.readlines()[1:]:
            fields = line.split()
            if fields[1] == want_local and fields[2] == want_remote:
                inode = fields[9]
    if inode is None:
        return None
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                if os.readlink(f"/proc/{pid}/fd/{fd}") == f"socket:[{inode}]":
                    return pid
            except OSError:
                continue
    return None


def worker_view(port: int, pids: set[int]) -> tuple[int | None, dict[str, Any]]:
    """On one fresh connection: which worker answers, and its ``/worlds`` (versions and content
    hashes) and the rules text of every world it has learned in."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    try:
        conn.request("GET", "/worlds")
        worlds = json.loads(conn.getresponse().read())["worlds"]
        pid = answering_pid(port, conn.sock.getsockname()[1], pids)
        rules = {}
        for w in worlds:
            if w["version"]:
                conn.request("GET", f"/rules/w{w['world']}")
                rules[w["world"]] = conn.getresponse().read().decode()
    finally:
        conn.close()
    view = {
        "versions": {w["world"]: w["version"] for w in worlds},
        "hashes": {w["world"]: w["content_hash"] for w in worlds},
        "rules": rules,
    }
    return pid, view


def rebuilt_from_log(url: str) -> dict[str, Any]:
    """The view a batch rebuild of the whole log gives (``rebuild_from_log``, as the start-up
    verification builds it)."""
    db = Database(Settings(database_url=url))
    kb = KnowledgeBase(KBConfig(), name="default")
    versions, hashes, rules = {}, {}, {}
    try:
        for world in range(5):
            with db.read() as conn:
                todo = events.events_of_world(conn, "default", world)
            rebuild_from_log(kb, world, todo)
            versions[world] = kb.version(world)
            hashes[world] = kb.content_hash(world)
            if versions[world]:
                rules[world] = kb.rules_text(world)
    finally:
        db.dispose()
    return {"versions": versions, "hashes": hashes, "rules": rules}


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_sixteen_clients_two_workers(
    server_factory: Any, database_url: str, tmp_path: Path
) -> None:
    url = database_url
    server = server_factory(
        url, tmp_path / "server.log", workers=2, FDT_SYNC_INTERVAL="0.2", FDT_SNAPSHOT_EVERY="25"
    )
    server.start(timeout=60)
    answers: list[Any] = []
    failures: list[str] = []
    threads = [
        threading.Thread(target=client_loop, args=(server.url, who, answers, failures))
        for who in range(CLIENTS)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert failures == []
    learned = CLIENTS * ROUNDS
    assert len(answers) == learned
    assert sorted(a["version"] for a in answers) == list(range(1, learned + 1))
    # both workers converge on the final version (background sync every 0.2 s) and on one tree:
    # a fresh connection per look, until each worker has answered with the final version
    assert server.proc is not None
    pids = worker_pids(server.proc.pid)
    assert len(pids) == 2, pids
    views: dict[int, dict[str, Any]] = {}
    deadline = time.monotonic() + 30
    while True:
        pid, view = worker_view(server.port, pids)
        if pid is not None and sum(view["versions"].values()) == learned:
            views[pid] = view
        if len(views) == 2 or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert len(views) == 2, f"not both workers answered at version {learned}: {list(views)}"
    first, second = views.values()
    assert first == second, "the two workers hold different trees"
    assert first == rebuilt_from_log(url), "the workers' trees are not the log's"
    server.stop()
    engine = create_engine(url)
    with engine.connect() as conn:
        keys = [k for (k,) in conn.execute(text("SELECT idempotency_key FROM events"))]
        seqs = [s for (s,) in conn.execute(text("SELECT seq FROM events WHERE world = 0"))]
    engine.dispose()
    # every request's experience in the log under its own key, once: a count alone let an
    # event logged without its key pass
    sent = [f"c{who}-{i}" for who in range(CLIENTS) for i in range(ROUNDS)]
    assert sorted(keys, key=str) == sorted(sent)
    assert sorted(seqs) == list(range(1, learned + 1))
