"""The types users see, checked by mypy (strict, with the project's configuration)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

USES = """
from typing import Any, assert_type

from clients import (
    AsyncFDTClient,
    Experience,
    FDTClient,
    LearnResult,
    PartlyStoredError,
    RulesFormat,
)


def blocking(fdt: FDTClient, fmt: RulesFormat, error: PartlyStoredError) -> None:
    assert_type(fdt.rules(1), str)
    assert_type(fdt.rules(1, format="json"), dict[str, Any])
    assert_type(fdt.rules(1, format=fmt), str | dict[str, Any])
    assert_type(error.results, list[LearnResult])
    assert_type(error.remaining, list[Experience])


async def asynchronous(fdt: AsyncFDTClient, fmt: RulesFormat) -> None:
    assert_type(await fdt.rules(1, format="fll"), str)
    assert_type(await fdt.rules(1, format=fmt), str | dict[str, Any])
"""


@pytest.mark.slow
def test_rules_formats_and_partly_stored_errors_are_typed(tmp_path: Path) -> None:
    """``PartlyStoredError.results`` and ``.remaining`` were ``list[Any]``; ``RulesFormat`` was
    not exported, so a format held in a variable could not be annotated without a private
    import."""
    api = pytest.importorskip("mypy.api")
    uses = tmp_path / "uses.py"
    uses.write_text(textwrap.dedent(USES), encoding="utf-8")

    out, err, status = api.run(
        [
            "--config-file",
            str(ROOT / "pyproject.toml"),
            "--cache-dir",
            str(tmp_path / "cache"),
            str(uses),
        ]
    )

    assert status == 0, out + err
