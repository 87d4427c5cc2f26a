"""deploy/haproxy.cfg, the cluster profile's balancer, run for real outside Docker.

Two stand-in replicas (stdlib HTTP servers that name themselves) take the place of api-1 and
api-2; the very same configuration file is started by the haproxy binary with their addresses in
the environment variables the compose file leaves at their defaults.
"""

from __future__ import annotations

import itertools
import re
import socket
import subprocess
import threading
import time
import urllib.request
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "deploy" / "haproxy.cfg"


class Replica:
    """A stand-in service replica: /ready answers 200 while ``ready``, /health 200 while
    ``alive``, anything else its name. As the service, it answers with the ``X-Request-ID`` it
    was sent (the ids of the requests it served, in ``request_ids``)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.ready = True
        self.alive = True
        self.request_ids: list[list[str]] = []
        replica = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                if self.path == "/ready":
                    status, body = (200, b"ready") if replica.ready else (503, b"not ready")
                elif self.path == "/health":
                    status, body = (200, b"ok") if replica.alive else (503, b"dying")
                else:
                    status, body = 200, replica.name.encode()
                    replica.request_ids.append(self.headers.get_all("X-Request-ID") or [])
                self.send_response(status)
                self.send_header("Content-Length", str(len(body)))
                for request_id in self.headers.get_all("X-Request-ID") or []:
                    self.send_header("X-Request-ID", request_id)
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, format: str, *args: object) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = int(self.server.server_address[1])
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(timeout=5)


@pytest.fixture
def replicas() -> Iterator[tuple[Replica, Replica]]:
    pair = (Replica("one"), Replica("two"))
    yield pair
    for replica in pair:
        replica.close()


def lb_env(kit, bind: str, replicas: tuple[Replica, Replica]) -> dict[str, str]:
    return kit.env(
        FDT_LB_BIND=bind,
        FDT_LB_API_1=f"127.0.0.1:{replicas[0].port}",
        FDT_LB_API_2=f"127.0.0.1:{replicas[1].port}",
    )


def test_config_is_valid_with_the_compose_defaults(kit) -> None:
    haproxy = kit.tool("haproxy", "Debian package haproxy")
    result = subprocess.run(
        [str(haproxy), "-c", "-f", str(CONFIG)],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
        env=kit.env(),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "[ALERT]" not in result.stderr


HAPROXY_TIME = {"us": 1e-6, "ms": 1e-3, "s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}


def defaults_timeout(name: str) -> float:
    """Seconds of ``timeout <name>`` in the config's ``defaults`` section (HAProxy's units: a
    bare number is milliseconds)."""
    defaults = CONFIG.read_text().split("\ndefaults\n", 1)[1].split("\n\n", 1)[0]
    found = re.search(rf"^\s*timeout {name} (\d+)(us|ms|s|m|h|d)?\s*$", defaults, re.M)
    assert found is not None, f"no timeout {name} in defaults"
    return int(found.group(1)) * HAPROXY_TIME[found.group(2) or "ms"]


def test_the_server_timeout_outlasts_the_clients_slow_calls() -> None:
    """The Python client waits ``SLOW_TIMEOUT`` (120 s) for a rollback, ``worlds()``, a
    ``learn_many()`` batch; the balancer's ``timeout server 60s`` answered them ``504`` after
    60 s (a /learn batch of 256 on a busy host, seen through this config) while the replica went
    on and committed: a rollback reported failed and not retried. The balancer now waits longer
    than the client, whose own timeout then acts as client.md says."""
    from clients import SLOW_TIMEOUT

    assert SLOW_TIMEOUT.read is not None
    assert defaults_timeout("server") > SLOW_TIMEOUT.read


def test_round_robin_over_both_replicas_and_a_not_ready_one_leaves(kit, replicas) -> None:
    haproxy = kit.tool("haproxy", "Debian package haproxy")
    port = kit.free_port()
    balancer = kit.start(
        [str(haproxy), "-db", "-f", str(CONFIG)],
        lb_env(kit, f"127.0.0.1:{port}", replicas),
        "haproxy",
    )
    url = f"http://127.0.0.1:{port}/decide"

    def answer() -> tuple[str, str]:
        status, headers, body = kit.http_get(url)
        assert status == 200, (status, body)
        return body.decode(), headers.get("x-fdt-replica", "")

    def both_in_rotation() -> bool:
        try:
            return {answer()[0] for _ in range(4)} == {"one", "two"}
        except OSError:
            return False

    kit.wait_until(both_in_rotation, 30, "both replicas behind haproxy", balancer.exited)
    seen = [answer() for _ in range(10)]
    bodies = [body for body, _ in seen]
    assert all(a != b for a, b in itertools.pairwise(bodies)), bodies  # alternates
    assert {replica for _, replica in seen} == {"api-1", "api-2"}  # the config's server names

    replicas[1].ready = False

    def only_one_left() -> bool:
        return {answer()[0] for _ in range(4)} == {"one"}

    kit.wait_until(only_one_left, 30, "a replica failing /ready leaves", balancer.exited)
    replicas[1].ready = True
    kit.wait_until(both_in_rotation, 30, "the replica comes back", balancer.exited)


def test_with_no_replica_ready_the_live_ones_go_on_serving(kit, replicas) -> None:
    """A database outage fails every replica's /ready at once: HAProxy took them all out and
    /decide through the balancer was its own 503 "No server is available", though each replica
    still serves /decide from memory. Now the replicas that answer /health take the requests
    while none is ready, and only then."""
    haproxy = kit.tool("haproxy", "Debian package haproxy")
    port = kit.free_port()
    balancer = kit.start(
        [str(haproxy), "-db", "-f", str(CONFIG)],
        lb_env(kit, f"127.0.0.1:{port}", replicas),
        "haproxy",
    )
    url = f"http://127.0.0.1:{port}/decide"

    def bodies(count: int = 4) -> set[str]:
        seen = set()
        for _ in range(count):
            status, _, body = kit.http_get(url)
            seen.add(f"{status} {body.decode()}")
        return seen

    def settled(expected: set[str]) -> bool:
        try:
            return bodies() == expected
        except OSError:
            return False

    both = {"200 one", "200 two"}
    kit.wait_until(lambda: settled(both), 30, "both replicas behind haproxy", balancer.exited)

    for replica in replicas:  # the shared database goes away
        replica.ready = False
    seen: set[str] = set()
    deadline = time.monotonic() + 7  # past the two failed checks, 2 s apart, that take one out
    while time.monotonic() < deadline:
        seen |= bodies(2)
        time.sleep(0.1)
    assert seen == both  # never a 503 meanwhile: out of fdt_replicas, at once in fdt_live
    assert bodies(8) == both  # every live replica, round-robin

    replicas[1].alive = False  # one process dies as well: the other serves alone
    kit.wait_until(lambda: settled({"200 one"}), 30, "a dead replica leaves", balancer.exited)

    replicas[1].alive = True
    replicas[1].ready = True  # the database is back for one replica: only it, ready, serves
    kit.wait_until(lambda: settled({"200 two"}), 30, "the ready replica alone", balancer.exited)


def raw_get(port: int, headers: list[tuple[str, str]]) -> tuple[int, dict[str, str]]:
    """A GET /decide over a plain socket, with exactly ``headers`` (repeats included: urllib
    and http.client keep one value per name)."""

    lines = ["GET /decide HTTP/1.1", f"Host: 127.0.0.1:{port}", "Connection: close"]
    lines += [f"{name}: {value}" for name, value in headers]
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    head = data.split(b"\r\n\r\n", 1)[0].decode("latin-1").split("\r\n")
    answer = {}
    for line in head[1:]:
        name, _, value = line.partition(":")
        answer[name.strip().lower()] = value.strip()
    return int(head[0].split()[1]), answer


HAPROXY_ID = re.compile(r"[0-9A-F]+:[0-9A-F]+_[0-9A-F]+:[0-9A-F]+_[0-9A-F]+_[0-9A-F]+:[0-9A-F]+")
"""The config's ``unique-id-format``: client and frontend address:port, time, counter, pid."""


def test_request_ids_pass_through_or_are_set_by_the_balancer(kit, replicas) -> None:
    """A client's acceptable X-Request-ID reaches the replica unchanged; none, two, or one the
    service would replace (a space, over 128 characters) is replaced by HAProxy's unique id,
    which the replica receives and the answer carries; HAProxy's own 503 carries one too."""
    haproxy = kit.tool("haproxy", "Debian package haproxy")
    port = kit.free_port()
    balancer = kit.start(
        [str(haproxy), "-db", "-f", str(CONFIG)],
        lb_env(kit, f"127.0.0.1:{port}", replicas),
        "haproxy",
    )

    def up() -> bool:
        try:
            return raw_get(port, [])[0] == 200
        except OSError:
            return False

    kit.wait_until(up, 30, "a replica behind haproxy", balancer.exited)
    for replica in replicas:
        replica.request_ids.clear()
    status, headers = raw_get(port, [("X-Request-ID", "client-id_42.a/b")])
    assert (status, headers["x-request-id"]) == (200, "client-id_42.a/b")
    # a comma is one more printable character to the service: not a list of two ids here either
    status, headers = raw_get(port, [("X-Request-ID", "a,b")])
    assert (status, headers["x-request-id"]) == (200, "a,b")
    sent = [
        [],
        [("X-Request-ID", "two words")],
        [("X-Request-ID", "x" * 129)],
        [("X-Request-ID", "a"), ("X-Request-ID", "b")],
    ]
    answered = []
    for headers_sent in sent:
        status, headers = raw_get(port, headers_sent)
        assert status == 200
        assert HAPROXY_ID.fullmatch(headers["x-request-id"]), headers
        answered.append(headers["x-request-id"])
    assert len(set(answered)) == len(answered)  # one id per request
    received = sorted(
        [ids for replica in replicas for ids in replica.request_ids], key=lambda ids: ids[0]
    )
    assert received == sorted([["client-id_42.a/b"], ["a,b"]] + [[a] for a in answered])

    for replica in replicas:  # nothing to serve: HAProxy answers itself
        replica.close()
    status, headers = 200, {}
    deadline = time.monotonic() + 15
    while status != 503 and time.monotonic() < deadline:
        status, headers = raw_get(port, [("X-Request-ID", "seen-at-the-balancer")])
    assert status == 503
    assert headers["x-request-id"] == "seen-at-the-balancer"
    # the balancer's log line, written once the session ends (maybe after the answer arrived)
    kit.wait_until(
        lambda: "{seen-at-the-balancer}" in balancer.output(),
        10,
        "the id in haproxy's log line",
        balancer.exited,
    )


def test_the_balancers_log_carries_the_path_without_the_query(kit, replicas) -> None:
    """The audit page accepts a read token as ``?token=``; the replica's access log writes it
    as ``REDACTED`` (``service.api.telemetry.redact_token``), while HAProxy's line (``option
    httplog``: the whole request line) wrote it whole. Its line now has the path alone, and the
    request id that leads to the replica's line, which has the query without the token."""
    haproxy = kit.tool("haproxy", "Debian package haproxy")
    port = kit.free_port()
    balancer = kit.start(
        [str(haproxy), "-db", "-f", str(CONFIG)],
        lb_env(kit, f"127.0.0.1:{port}", replicas),
        "haproxy",
    )

    def up() -> bool:
        try:
            return kit.http_get(f"http://127.0.0.1:{port}/health")[0] == 200
        except OSError:
            return False

    kit.wait_until(up, 30, "a replica behind haproxy", balancer.exited)
    secret = "s3cret-read-token"
    path = "/ui/worlds/w1"
    request = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}?kb=nav&token={secret}&%74oken={secret}x&version=3",
        headers={"X-Request-ID": "token-in-the-query"},
    )
    with urllib.request.urlopen(request, timeout=5) as response:
        assert response.status == 200
    kit.wait_until(
        lambda: "{token-in-the-query}" in balancer.output(),
        10,
        "the request's line in haproxy's log",
        balancer.exited,
    )
    [line] = [row for row in balancer.output().splitlines() if "{token-in-the-query}" in row]
    assert f'"GET {path} HTTP/1.1"' in line, line
    assert secret not in balancer.output()
    assert "?" not in line, line
    assert "token=" not in line, line
