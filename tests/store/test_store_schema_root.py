"""Where the service finds alembic.ini and migrations/ (``service.store.migrate.schema_root``):
``FDT_APP_DIR``, else a checkout's own, else the copy a built package carries."""

from __future__ import annotations

from pathlib import Path

from service.store.migrate import schema_root


def tree(root: Path, *paths: str) -> Path:
    """``root`` holding ``paths`` (folders end in ``/``); its ``service/store`` folder."""
    for path in paths:
        target = root / path
        if path.endswith("/"):
            target.mkdir(parents=True, exist_ok=True)
        else:
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text("")
    store = root / "service" / "store"
    store.mkdir(parents=True, exist_ok=True)
    return store


def test_a_checkout_uses_its_own_migrations_over_a_stray_copy(tmp_path: Path) -> None:
    """A copy in service/store/schema (an unpacked wheel, a manual copy) came first: a
    migration added to the checkout's migrations/ was ignored by the start's upgrade, and
    the schema it made was served as a newer release's."""
    store = tree(tmp_path, "pyproject.toml", "migrations/", "service/store/schema/migrations/")
    assert schema_root({}, store) == tmp_path


def test_an_installed_package_uses_the_copy_it_carries(tmp_path: Path) -> None:
    site = tmp_path / "site-packages"
    store = tree(site, "service/store/schema/migrations/")
    assert schema_root({}, store) == store / "schema"


def test_fdt_app_dir_comes_first(tmp_path: Path) -> None:
    store = tree(tmp_path, "pyproject.toml", "migrations/")
    assert schema_root({"FDT_APP_DIR": "/app"}, store) == Path("/app")
    assert schema_root({"FDT_APP_DIR": ""}, store) == tmp_path


def test_no_migrations_anywhere_points_at_the_checkout_folder(tmp_path: Path) -> None:
    """``migrations_problem`` then names the folder and says to set FDT_APP_DIR."""
    store = tree(tmp_path / "site-packages")
    assert schema_root({}, store) == tmp_path / "site-packages"
