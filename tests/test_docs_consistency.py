"""Docs that quote the same thing agree (the demo's results table), every relative link and
anchor exists, and what a page names is there: its ``FDT_*`` variables, repository paths and
``make`` commands, docs/api.md's table of operations against ``/openapi.json``, the balancer's
backends in the third-replica recipe and the compose file's own variables with their defaults
(tests/test_readme.py checks the configuration tables)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _results(path: str) -> list[list[str]]:
    text = (ROOT / path).read_text(encoding="utf-8")
    block = text.split("| | fuzzy DT | crisp DT |", 1)[1].split("\n\n", 1)[0]
    return [[c.strip() for c in line.split("|")[2:-1]] for line in block.splitlines()[2:]]


def test_readme_and_demo_md_quote_the_same_results() -> None:
    assert _results("README.md") == _results("docs/demo.md")


def _slug(heading: str) -> str:
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_relative_links_and_anchors_exist(doc: Path) -> None:
    for target in re.findall(r"\]\(([^)#][^)]*|#[^)]+)\)", doc.read_text(encoding="utf-8")):
        if target.startswith("http"):
            continue
        path, _, anchor = target.partition("#")
        dest = (doc.parent / path) if path else doc
        assert dest.exists(), target
        if anchor:
            heads = re.findall(r"^#+\s+(.*)$", dest.read_text(encoding="utf-8"), flags=re.M)
            assert anchor in {_slug(h) for h in heads}, target


def test_monitoring_says_what_the_examples_gauge_shows_across_workers() -> None:
    """``fdt_tree_examples`` is combined with ``livemax`` over the workers: after a rollback
    lowers the count (the version still grows), a worker not caught up yet shows its higher count
    from before. The docs called it "the newest any live worker holds"."""
    from service.api.telemetry import Metrics

    metrics = Metrics()
    assert metrics.tree_examples._multiprocess_mode == "livemax"
    assert metrics.tree_version._multiprocess_mode == "livemax"
    text = " ".join((ROOT / "docs" / "operations.md").read_text(encoding="utf-8").split())
    assert "the newest any live worker holds" not in text
    assert "the examples are the highest count, not the newest: after a rollback" in text
    api = " ".join((ROOT / "docs" / "api.md").read_text(encoding="utf-8").split())
    assert "the tree gauges are the newest a live worker holds" not in api


def _code(doc: Path) -> list[str]:
    """The code spans and the lines of the code blocks of a page, whitespace collapsed."""
    text = doc.read_text(encoding="utf-8")
    blocks = re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.M | re.S)
    rest = re.sub(r"^```[a-z]*\n.*?^```", "", text, flags=re.M | re.S)
    lines = [line for block in blocks for line in block.splitlines()]
    return [" ".join(s.split()) for s in [*re.findall(r"`([^`\n]+)`", rest), *lines]]


NOT_VARIABLES = {
    "FDT_TOKEN": "the misspelling the unknown-variable check refuses (configuration.md)",
    "FDT_W4_LOOKAHEAD": "a temporary switch of one measured experiment (demo.md §7)",
    "FDT_W4_SPELL": "a temporary switch of one measured experiment (demo.md §7)",
}


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_fdt_variable_the_docs_name_is_known(doc: Path) -> None:
    """An ``FDT_*`` name no setting or other project variable has would stop the service at
    start (``unknown_variables``) when an operator copies it from the page."""
    from service.settings import NOT_SETTING_PREFIXES, NOT_SETTINGS, setting_names

    known = set(setting_names()) | NOT_SETTINGS | set(NOT_VARIABLES)
    named = set(re.findall(r"\bFDT_[A-Z0-9_]*[A-Z0-9]\b", doc.read_text(encoding="utf-8")))
    unknown = {n for n in named - known if not f"{n}_".startswith(NOT_SETTING_PREFIXES)}
    assert sorted(unknown) == []


TOP_LEVEL = ("Dockerfile", ".dockerignore", "docker-compose.yml", "Makefile", "alembic.ini")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_repository_path_the_docs_name_exists(doc: Path) -> None:
    """A file or folder of the repository a page names (``deploy/haproxy.cfg``,
    ``tests/perf/test_rollback_perf.py``, ``service/api/errors.py``) is there."""
    text = doc.read_text(encoding="utf-8")
    pattern = (
        r"(?<![\w./-])((?:service|sim_client|clients|deploy|tests|migrations|docs|\.ci)/[\w./-]*\w)"
    )
    named = set(re.findall(pattern, text))
    named |= {name for name in TOP_LEVEL if f"`{name}`" in text}
    assert sorted(p for p in named if not (ROOT / p).exists()) == []


def _make_targets_and_variables() -> tuple[set[str], set[str]]:
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    targets = set(re.findall(r"^([a-z][a-z-]*):", makefile, flags=re.M))
    variables = set(re.findall(r"^([A-Z_]+) +\?=", makefile, flags=re.M))
    return targets, variables


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_make_command_the_docs_give_exists(doc: Path) -> None:
    """``make <target> [VAR=…]`` in a page's code is a target of the Makefile with variables it
    reads (``make serve PORT=…``, ``make test TEST_WORKERS=0``)."""
    targets, variables = _make_targets_and_variables()
    command = (
        r"(?:^|[;&|] *|\$\(|^\S+=\S+ )make ((?:[A-Z_]+=\S* )*)([a-z][a-z-]*)((?: [A-Z_]+=\S*)*)"
    )
    commands = [m.groups() for code in _code(doc) for m in re.finditer(command, code)]
    for before, target, after in commands:
        assert target in targets, target
        for name in re.findall(r"([A-Z_]+)=", before + after):
            assert name in variables, f"make {target} {name}=…"


def test_the_api_overview_table_is_the_openapi_document(tmp_path: Path) -> None:
    """docs/api.md's table lists every operation of ``/openapi.json`` with the scope the document
    declares and the query parameters the route takes, and nothing else but ``GET /`` (the
    redirect to the audit page, not in the document); ``/kbs`` takes ``kb`` and ignores it."""
    from service.app import create_app
    from service.settings import Settings

    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'openapi.sqlite3'}"))
    served: dict[tuple[str, str], tuple[str, set[str]]] = {}
    served_formats: dict[tuple[str, str], list[str]] = {}
    for path, operations in app.openapi()["paths"].items():
        for method, op in operations.items():
            scopes = [s["bearerAuth"][0] for s in op.get("security", []) if s]
            query = {p["name"] for p in op.get("parameters", []) if p["in"] == "query"}
            served[method.upper(), path] = (scopes[0] if scopes else "—", query)
            served_formats[method.upper(), path] = next(
                (p["schema"]["enum"] for p in op.get("parameters", []) if p["name"] == "format"), []
            )
    api = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    table = api.split("| Method, path | Scope | Body → answer |\n", 1)[1].split("\n\n", 1)[0]
    documented: dict[tuple[str, str], tuple[str, set[str]]] = {}
    for row in table.splitlines()[1:]:
        first, scope_cell = [c.strip() for c in row.strip("|").split(" | ")][:2]
        scopes = [s.strip() for s in scope_cell.split(",")]
        for i, (method, target) in enumerate(re.findall(r"`(GET|POST) ([^`]+)`", first)):
            path, _, query = target.partition("?")
            params = dict(re.findall(r"(\w+)=([^&]*)", query))
            scope = scopes[min(i, len(scopes) - 1)]
            documented[method, path] = (scope, set(params))
            if "format" in params:  # the formats a route serves, e.g. text|json|fll
                formats = [p for p in served_formats[method, path] if p]
                assert params["format"].split("\\|") == formats, (path, params["format"])
    assert documented.pop(("GET", "/")) == ("—", set())
    served["GET", "/kbs"][1].discard("kb")
    served["POST", "/kbs"][1].discard("kb")
    assert documented == served


def test_the_third_replica_recipe_names_every_backend_that_lists_the_replicas() -> None:
    """operations.md's "A third replica" said to add its ``server`` line to ``deploy/haproxy.cfg``
    when the file had one backend; since the database-outage backend ``fdt_live`` came, a replica
    added to ``fdt_replicas`` alone was left out of the balancer in an outage."""
    config = (ROOT / "deploy" / "haproxy.cfg").read_text(encoding="utf-8")
    backends = [
        name
        for name, body in re.findall(r"^backend (\S+)\n(.*?)(?=^\S|\Z)", config, flags=re.M | re.S)
        if "server api-2 " in body
    ]
    assert len(backends) >= 2, backends
    text = (ROOT / "docs" / "operations.md").read_text(encoding="utf-8")
    recipe = next(p for p in text.split("\n\n") if p.startswith("A third replica"))
    assert [b for b in backends if f"`{b}`" not in recipe] == []


def test_the_compose_variables_table_gives_the_compose_file_defaults() -> None:
    """operations.md's table of the variables only the compose file reads lists each
    ``${FDT_…:-default}`` of docker-compose.yml (a setting such as ``FDT_WORKERS`` aside) with
    that default."""
    from service.settings import setting_names

    compose = (ROOT / "docker-compose.yml").read_text(encoding="utf-8")
    defaults = dict(re.findall(r"\$\{(FDT_[A-Z_]+):-([^}]*)\}", compose))
    compose_only = {k: v for k, v in defaults.items() if k not in setting_names()}
    text = (ROOT / "docs" / "operations.md").read_text(encoding="utf-8")
    table = text.split("Variables that only the compose file reads:\n\n", 1)[1].split("\n\n")[0]
    documented: dict[str, str] = {}
    for row in table.splitlines()[2:]:
        names, default = [c.strip() for c in row.strip("|").split(" | ")][:2]
        for name in re.findall(r"`(FDT_[A-Z_]+)`", names):
            documented[name] = default.strip("`")
    assert documented == compose_only
