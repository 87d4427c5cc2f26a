"""Markdown tables whose cells may hold any text: the one table writer of the simulator's
reports (``results.md`` of ``baselines``, the demo's ``report.md``, the sweep's ``sweep.md``).

A cell reads back as the text it holds, whatever that is: before, each writer joined its
cells with ``|`` as they were, so an arena named ``a|b`` (an arena's name may hold it,
docs/simulator.md §2) split its row into one cell too many, a line break in a folder's name
ended the table, and ``*x*`` came out in italics. Cells that are Markdown on purpose
(``**all**``) say so with :class:`Markdown`; :func:`strong` makes one.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

_SIGNIFICANT = re.compile(r"[\\`*|\[\]<>~&$]|(?<![^\W_])_|_(?![^\W_])")
"""What inline Markdown (GitHub's, tables and math included) reads as markup: the backslash
itself, code, emphasis, cell bounds, links and images, HTML, strikethrough, entities and math;
``_`` too, except between two letters or digits, where GitHub never reads it as emphasis (so
``eval_open`` stays as it is)."""

_LINE_BREAK = re.compile(r"\r\n|[\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029]")
"""The line boundaries of :meth:`str.splitlines`: any of them ends a table row."""


class Markdown(str):
    """A cell that is Markdown already, written as it is (its text escaped where it was made,
    as :func:`strong` does)."""


def escape_cell(value: object) -> str:
    """``value`` as the text of one table cell: each character Markdown would read as markup
    backslash-escaped, each line break a ``<br>``; a :class:`Markdown` cell as it is.

    >>> escape_cell("a|b"), escape_cell("*x*"), escape_cell(1.5)
    ('a\\\\|b', '\\\\*x\\\\*', '1.5')
    >>> print(escape_cell("eval_open"), escape_cell("_x_"), escape_cell("two\\nlines"))
    eval_open \\_x\\_ two<br>lines
    >>> print(escape_cell(Markdown("**all**")))
    **all**
    """
    if isinstance(value, Markdown):
        return str(value)
    escaped = _SIGNIFICANT.sub(lambda m: "\\" + m.group(0), str(value))
    return _LINE_BREAK.sub("<br>", escaped)


def strong(text: object) -> Markdown:
    """``text`` in bold, as a cell.

    >>> print(strong("met"), strong("a*b"))
    **met** **a\\*b**
    """
    return Markdown(f"**{escape_cell(text)}**")


def markdown_table(headers: Sequence[object], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub-flavoured Markdown table, every header and cell through :func:`escape_cell`.

    >>> print(markdown_table(["arena", "runs"], [["a|b", 1]]))
    | arena | runs |
    | --- | --- |
    | a\\|b | 1 |
    """

    def line(cells: Sequence[object]) -> str:
        return "| " + " | ".join(escape_cell(c) for c in cells) + " |"

    rule = "| " + " | ".join("---" for _ in headers) + " |"
    return "\n".join([line(headers), rule, *(line(row) for row in rows)])
