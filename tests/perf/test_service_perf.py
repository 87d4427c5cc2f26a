"""Service benchmarks (``make bench``): a real uvicorn on loopback, loaded by ``wrk``.

Figures are printed as ratios against baselines measured in the same run:
- ``/decide`` requests/s at 1 and 8 connections vs ``/health`` (a trivial endpoint of the same
  app); target ≥ 0.8×;
- percepts/s with batches of 100 per request vs single requests; target ≥ 20×;
  both also print the server's CPU time per request (or percept), read from ``/proc``: on a
  shared machine it moves less than the rates, which follow whatever else runs;
- durable ``/learn``: throughput and p50/p99 latency (sequential and 8 threads);
- resident memory with 5 worlds × 10,000 experiences, of the server that learned them and of one
  restarted on them; target ≤ 300 MB for each.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
UVICORN = Path(sys.executable).with_name("uvicorn")
WRK = shutil.which("wrk")
TERMS = ("TLB", "TLE", "TSL", "TFW", "TSR", "TRI", "TRB")
WORLD_SENSORS = {
    0: [0, 0, 0, 0, 0, 0],
    1: [0, 0, 800, 800, 0, 0],
    2: [800, 0, 0, 800, 0, 0],
    3: [800, 0, 800, 0, 800, 0],
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Uvicorn:
    def __init__(self, tmp: Path, **env: str) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {
            **os.environ,
            "FDT_DATABASE_URL": f"sqlite:///{tmp / 'bench.sqlite3'}",
            "FDT_LOG_LEVEL": "warning",
            **env,
        }
        self.log = tmp / "uvicorn.log"
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, timeout: float = 600.0) -> float:
        cmd = [
            str(UVICORN), "--factory", "service.app:create_app", "--host", "127.0.0.1",
            "--port", str(self.port), "--log-level", "warning", "--no-access-log",
        ]  # fmt: skip
        started = time.perf_counter()
        with self.log.open("ab") as out:
            self.proc = subprocess.Popen(
                cmd, cwd=ROOT, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                start_new_session=True,
            )  # fmt: skip
        while time.perf_counter() - started < timeout:
            assert self.proc.poll() is None, self.log.read_text()[-2000:]
            try:
                if httpx.get(f"{self.url}/ready", timeout=2).status_code == 200:
                    return time.perf_counter() - started
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError("uvicorn did not become ready")

    def rss_mb(self) -> float:
        assert self.proc is not None
        status = Path(f"/proc/{self.proc.pid}/status").read_text()
        match = re.search(r"VmRSS:\s+(\d+) kB", status)
        assert match
        return int(match.group(1)) / 1024

    def cpu_seconds(self) -> float:
        """User + system CPU time of the server process so far (all its threads)."""
        assert self.proc is not None
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


@pytest.fixture
def server(tmp_path: Path) -> Iterator[Uvicorn]:
    s = Uvicorn(tmp_path)
    s.start()
    yield s
    s.stop()


def experience(rng: random.Random, world: int) -> dict[str, Any]:
    angle = rng.uniform(-179, 179)
    percept: dict[str, Any] = {"sensors": WORLD_SENSORS[min(world, 3)], "goal_angle": angle}
    if world == 4:
        percept["wall_side"] = rng.choice(("LE", "RI"))
    return {"percept": percept, "action": rng.choice(TERMS), "useful": rng.random() < 0.8}


def train(url: str, per_world: int, rng: random.Random, batch: int = 256) -> None:
    with httpx.Client(base_url=url, timeout=600) as client:
        for world in range(5):
            done = 0
            while done < per_world:
                n = min(batch, per_world - done)
                r = client.post("/learn", json=[experience(rng, world) for _ in range(n)])
                assert r.status_code == 200, r.text
                done += n


def wrk_run(url: str, path: str, connections: int, body: str | None, seconds: int = 5) -> str:
    """``wrk``'s report for one run (no non-2xx answer allowed)."""
    assert WRK is not None
    script = Path(f"/tmp/fdt-wrk-{os.getpid()}-{connections}.lua")
    if body is None:
        script.write_text("wrk.method = 'GET'\n")
    else:
        script.write_text(
            "wrk.method = 'POST'\nwrk.headers['Content-Type'] = 'application/json'\n"
            f"wrk.body = [==[{body}]==]\n"
        )
    threads = min(connections, 2)
    out = subprocess.run(
        [WRK, f"-t{threads}", f"-c{connections}", f"-d{seconds}s", "-s", str(script), url + path],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    script.unlink()
    assert "Non-2xx" not in out, out
    return out


def wrk(url: str, path: str, connections: int, body: str | None, seconds: int = 5) -> float:
    """Requests per second."""
    out = wrk_run(url, path, connections, body, seconds)
    match = re.search(r"Requests/sec:\s+([\d.]+)", out)
    assert match, out
    return float(match.group(1))


def load(
    server: Uvicorn, path: str, connections: int, body: str | None, seconds: int = 5
) -> tuple[float, float]:
    """Requests per second and the server's CPU µs per request over one ``wrk`` run."""
    before = server.cpu_seconds()
    out = wrk_run(server.url, path, connections, body, seconds)
    cpu = server.cpu_seconds() - before
    rate = re.search(r"Requests/sec:\s+([\d.]+)", out)
    count = re.search(r"(\d+) requests in", out)
    assert rate, out
    assert count, out
    return float(rate.group(1)), cpu / max(1, int(count.group(1))) * 1e6


needs_wrk = pytest.mark.skipif(WRK is None, reason="wrk is not installed (apt-get install wrk)")


@pytest.mark.perf
@needs_wrk
def test_decide_vs_trivial_endpoint(server: Uvicorn) -> None:
    train(server.url, 60, random.Random(1))
    body = '{"sensors": [800, 0, 0, 800, 0, 0], "goal_angle": 30.0}'
    wrk(server.url, "/health", 8, None, seconds=2)  # warm-up
    print()
    for connections in (1, 8):
        floor, floor_cpu = load(server, "/health", connections, None)
        decide, decide_cpu = load(server, "/decide", connections, body)
        print(
            f"/decide at {connections} connection(s): {decide:.0f} req/s, /health {floor:.0f} "
            f"req/s, ratio {decide / floor:.2f} (target >= 0.8); server CPU per request "
            f"{decide_cpu:.0f} µs vs {floor_cpu:.0f} µs, ratio {floor_cpu / decide_cpu:.2f}"
        )


@pytest.mark.perf
@needs_wrk
def test_batched_decide_throughput(server: Uvicorn) -> None:
    train(server.url, 60, random.Random(2))
    rng = random.Random(3)
    one = '{"sensors": [800, 0, 0, 800, 0, 0], "goal_angle": 30.0}'
    percepts = [
        {"sensors": WORLD_SENSORS[rng.randrange(4)], "goal_angle": round(rng.uniform(-170, 170))}
        for _ in range(100)
    ]
    batch = json.dumps(percepts)
    single, single_cpu = load(server, "/decide", 8, one)
    batched, batch_cpu = load(server, "/decide", 8, batch)
    batched *= 100
    batch_cpu /= 100
    print(
        f"\npercepts/s: single {single:.0f}, batches of 100 {batched:.0f}, "
        f"ratio {batched / single:.1f} (target >= 20); server CPU per percept {single_cpu:.0f} "
        f"µs single, {batch_cpu:.1f} µs batched, ratio {single_cpu / batch_cpu:.1f}"
    )


@pytest.mark.perf
def test_durable_learn_throughput_and_latency(server: Uvicorn) -> None:
    rng = random.Random(4)
    latencies: list[float] = []
    with httpx.Client(base_url=server.url, timeout=60) as client:
        start = time.perf_counter()
        for i in range(300):
            t = time.perf_counter()
            r = client.post("/learn", json={**experience(rng, i % 4), "idempotency_key": f"s{i}"})
            latencies.append(time.perf_counter() - t)
            assert r.status_code == 200
        sequential = 300 / (time.perf_counter() - start)
    q = statistics.quantiles(latencies, n=100)
    print(
        f"\ndurable /learn, 1 client: {sequential:.0f}/s, p50 {q[49] * 1e3:.1f} ms, "
        f"p99 {q[98] * 1e3:.1f} ms"
    )
    parallel: list[float] = []

    def client_loop(who: int) -> None:
        r_ = random.Random(who)
        with httpx.Client(base_url=server.url, timeout=60) as c:
            for i in range(40):
                t = time.perf_counter()
                assert c.post("/learn", json=experience(r_, i % 4)).status_code == 200
                parallel.append(time.perf_counter() - t)

    start = time.perf_counter()
    threads = [threading.Thread(target=client_loop, args=(w,)) for w in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    rate = len(parallel) / (time.perf_counter() - start)
    q = statistics.quantiles(parallel, n=100)
    print(
        f"durable /learn, 8 clients: {rate:.0f}/s, p50 {q[49] * 1e3:.1f} ms, "
        f"p99 {q[98] * 1e3:.1f} ms"
    )


@pytest.mark.perf
@pytest.mark.timeout(3600)
def test_memory_with_five_worlds_of_ten_thousand(tmp_path: Path) -> None:
    s = Uvicorn(tmp_path, FDT_SQLITE_SYNCHRONOUS="NORMAL", FDT_SNAPSHOT_EVERY="2000")
    s.start()
    try:
        start = time.perf_counter()
        train(s.url, 10_000, random.Random(5))
        trained = time.perf_counter() - start
        rss_trained = s.rss_mb()
    finally:
        s.stop()
    restart = Uvicorn(tmp_path)
    startup = restart.start()
    try:
        with httpx.Client(base_url=restart.url, timeout=120) as client:
            worlds = client.get("/worlds").json()["worlds"]
        rss = restart.rss_mb()
    finally:
        restart.stop()
    assert [w["version"] for w in worlds] == [10_000] * 5
    print(
        f"\n5 worlds x 10,000 experiences: trained in {trained:.0f} s ({50_000 / trained:.0f}/s "
        f"in batches of 256); RSS after training {rss_trained:.0f} MB; restart (snapshots + log "
        f"+ verification) {startup:.1f} s, RSS {rss:.0f} MB (target <= 300 MB for each)"
    )
    # both processes hold the 5 x 10,000: the one that learned them (whatever learning kept
    # besides the trees counts here) and the one that loaded them; measured 124 and 137 MB
    assert rss_trained <= 300
    assert rss <= 300
