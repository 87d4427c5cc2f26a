"""House rules that keep the learning core pure (DESIGN §2)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN_IN_CORE = {"fastapi", "starlette", "sqlalchemy", "httpx", "alembic", "uvicorn", "psycopg"}


def imported_roots(path: Path) -> set[str]:
    """Top-level package names a module imports (absolute imports only)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def core_modules() -> list[Path]:
    return sorted((ROOT / "service" / "core").rglob("*.py"))


def test_core_has_modules() -> None:
    assert core_modules(), "service/core must exist"


@pytest.mark.parametrize("module", core_modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_core_imports_no_web_or_sql(module: Path) -> None:
    bad = imported_roots(module) & FORBIDDEN_IN_CORE
    assert not bad, f"{module.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("module", core_modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_core_imports_nothing_from_service_outside_core(module: Path) -> None:
    tree = ast.parse(module.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            name = node.module
            if name.startswith("service.") and not name.startswith("service.core"):
                pytest.fail(f"{module.relative_to(ROOT)} imports {name}")


def test_sim_client_talks_to_service_only_through_clients() -> None:
    for module in sorted((ROOT / "sim_client").rglob("*.py")):
        roots = imported_roots(module)
        assert "service" not in roots, f"{module.relative_to(ROOT)} imports the service directly"


LAYERS = ("core", "store", "runtime", "api", "ui")
"""docs/architecture.md: ``ui -> api -> runtime -> store -> core``, each importing only the
layers below it (any of them); ``settings`` is below every layer but ``core``."""


def service_imports(path: Path) -> set[str]:
    """The ``service.<part>`` names a module imports, anywhere in it (also inside functions)."""
    parts: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        parts.update(n.split(".")[1] for n in names if n.startswith("service."))
    return parts


@pytest.mark.parametrize("layer", LAYERS)
def test_a_layer_imports_only_the_layers_below_it(layer: str) -> None:
    allowed = set(LAYERS[: LAYERS.index(layer) + 1]) | ({"settings"} if layer != "core" else set())
    modules = sorted((ROOT / "service" / layer).rglob("*.py"))
    assert modules, layer
    for module in modules:
        upward = service_imports(module) - allowed
        assert not upward, (
            f"{module.relative_to(ROOT)} imports {sorted(f'service.{u}' for u in upward)}"
        )


def test_the_layer_rule_sees_the_imports_the_doc_names() -> None:
    """The rule is not vacuous: ui -> api and api -> store are there (and allowed)."""
    service = ROOT / "service"
    assert "api" in service_imports(service / "ui" / "access.py")
    assert "store" in service_imports(service / "api" / "deps.py")
