"""The README says what the code does: its commands, its configuration table (defaults, bounds and
choices, as docs/configuration.md's), its Python example."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Literal, get_args, get_origin

import httpx
import pytest

from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_readme_opens_with_the_demo_and_test_commands() -> None:
    first_block = README.split("```sh", 1)[1].split("```", 1)[0]
    commands = [line.split("#")[0].strip() for line in first_block.splitlines() if line.strip()]
    assert [c for c in commands if c] == ["make demo", "make test"]
    assert "make test" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")


@pytest.mark.parametrize("doc", ["README.md", "docs/configuration.md"])
def test_configuration_table_lists_every_setting_and_nothing_else(doc: str) -> None:
    text = (ROOT / doc).read_text(encoding="utf-8")
    documented = set(re.findall(r"^\| `(FDT_[A-Z_]+)` \|", text, flags=re.MULTILINE))
    settings = {f"FDT_{name.upper()}" for name in Settings.model_fields}
    assert documented == settings


@pytest.mark.parametrize("doc", ["README.md", "docs/configuration.md"])
def test_configuration_defaults_in_the_table_are_the_code_defaults(doc: str) -> None:
    text = (ROOT / doc).read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| `(FDT_[A-Z_]+)` \| ([^|]+) \|", text, flags=re.MULTILINE))
    for name, field in Settings.model_fields.items():
        default = field.default
        if default is None or (isinstance(default, str) and not default):
            continue
        cell = rows[f"FDT_{name.upper()}"]
        shown = str(default).lower() if isinstance(default, bool) else str(default)
        assert shown in cell.replace("`", ""), f"FDT_{name.upper()}: {cell!r} vs {default!r}"


def _bounds(name: str) -> list[float]:
    """The numeric bounds (``ge``, ``gt``, ``le``, ``lt``) pydantic enforces on a setting."""
    out = []
    for rule in Settings.model_fields[name].metadata:
        for attr in ("ge", "gt", "le", "lt"):
            value = getattr(rule, attr, None)
            if isinstance(value, int | float):
                out.append(value)
    return out


@pytest.mark.parametrize("doc", ["README.md", "docs/configuration.md"])
def test_configuration_ranges_in_the_table_are_the_code_bounds(doc: str) -> None:
    """A bound the code enforces is in the setting's row (the caps of 60 s and 3,600 s on the
    flush and sync intervals were not)."""
    text = (ROOT / doc).read_text(encoding="utf-8")
    rows = dict(
        re.findall(r"^\| `(FDT_[A-Z_]+)` \| [^|]+ \| ([^\n]+) \|$", text, flags=re.MULTILINE)
    )
    for name in Settings.model_fields:
        cell = rows[f"FDT_{name.upper()}"]
        for bound in _bounds(name):
            shown = {f"{bound:g}", f"{bound:,g}"}
            if isinstance(bound, int):  # :g writes 2147483647 as 2.14748e+09
                shown |= {f"{bound}", f"{bound:,}"}
            assert any(form in cell for form in shown), (
                f"FDT_{name.upper()}: no {bound:g} in {cell!r}"
            )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def served(tmp_path: Path) -> Iterator[str]:
    port = _free_port()
    env = {
        "PATH": str(Path(sys.executable).parent) + ":/usr/bin:/bin",
        "FDT_DATABASE_URL": f"sqlite:///{tmp_path / 'readme.sqlite3'}",
    }
    process = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app",
         "--host", "127.0.0.1", "--port", str(port)],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{base}/ready", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert process.poll() is None, "the service exited at start"
            time.sleep(0.2)
        else:
            pytest.fail("the service did not become ready within 60 s")
        yield base
    finally:
        process.terminate()
        process.wait(timeout=30)


def test_the_python_example_runs_against_the_service(
    served: str, capsys: pytest.CaptureFixture[str]
) -> None:
    block = README.split("```python", 1)[1].split("```", 1)[0]
    code = block.replace("http://127.0.0.1:8000", served)
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "# w1 · knowledge base default · version 1" in printed


def test_the_curl_examples_answer_as_shown(served: str) -> None:
    percept = {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0, "robot_id": "r1"}
    decision = httpx.post(f"{served}/decide", json=percept).json()
    assert (decision["world"], decision["explore"], decision["explore_reason"]) == (
        1,
        True,
        "no_knowledge",
    )
    learned = httpx.post(
        f"{served}/learn",
        headers={"Idempotency-Key": "r1-1"},
        json={"percept": percept, "action": "TSL", "useful": True},
    ).json()
    assert (learned["learned"], learned["world"], learned["version"]) == (True, 1, 1)
    rules = httpx.get(f"{served}/rules/w1").text
    assert rules.startswith("# w1 · knowledge base default · version 1 · 1 example · ")
    assert "THEN turn is TSL  [cover 1]" in rules


@pytest.mark.parametrize("doc", ["README.md", "docs/configuration.md"])
def test_configuration_choices_in_the_table_are_the_code_choices(doc: str) -> None:
    """A setting that takes one of a few values (``FDT_SQLITE_SYNCHRONOUS``, ``FDT_LOG_LEVEL``,
    ``FDT_DEFAULT_KB_MODE``) names every one of them in its row."""
    text = (ROOT / doc).read_text(encoding="utf-8")
    rows = dict(
        re.findall(r"^\| `(FDT_[A-Z_]+)` \| [^|]+ \| ([^\n]+) \|$", text, flags=re.MULTILINE)
    )
    for name, field in Settings.model_fields.items():
        choices = get_args(field.annotation) if get_origin(field.annotation) is Literal else ()
        for choice in choices:
            assert f"`{choice}`" in rows[f"FDT_{name.upper()}"], (name, choice)


def test_readme_says_what_plain_uvicorn_workers_do_with_a_refused_start() -> None:
    """Each worker of plain ``uvicorn --workers N`` refused in one line exits 3 and uvicorn's
    parent stops, exit status 0 (``service.app.refused_status``, docs/configuration.md); the
    README still said uvicorn restarts each such worker without end, as before that fix."""
    flat = " ".join(README.split())
    sentences = [s for s in flat.split(". ") if "plain `uvicorn --workers N`" in s]
    assert sentences
    for sentence in sentences:
        assert "restarts each worker" not in sentence
        assert "exits 3" in sentence
        assert "exit status 0" in sentence
