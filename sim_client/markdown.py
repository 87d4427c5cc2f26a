"""Markdown tables whose cells may hold any text: the one table writer of the simulator's
reports (``results.md`` of ``baselines``, the demo's ``report.md``, the sweep's ``sweep.md``).

A cell reads back as the text it holds, whatever that is: before, each writer joined its
cells with ``|`` as they were, so an arena named ``a|b`` (an arena's name may hold it,
docs/simulator.md §2) split its row into one cell too many, a line break in a folder's name
ended the table, and ``*x*`` came out in italics. Cells that are Markdown on purpose
(``**all**``) say so with :class:`Markdown`; :func:`strong` makes one.

Outside tables the same holds: a heading or a bold name (:func:`escape_inline`, as the sweep's
``## {controller}`` and the bold controller before each collision table of ``report.md``) and
a link or picture (:func:`link`, :func:`image`: the text escaped, the target percent-encoded)
read as the name they were given.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import PurePath
from urllib.parse import quote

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


def _escape_markup(value: object) -> str:
    """``str(value)`` with each character inline Markdown reads as markup backslash-escaped."""
    return _SIGNIFICANT.sub(lambda m: "\\" + m.group(0), str(value))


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
    return _LINE_BREAK.sub("<br>", _escape_markup(value))


def escape_inline(value: object) -> str:
    """``value`` as the text of a heading or of bold text: escaped as :func:`escape_cell`
    does, each line break a space (a break would end the heading or the bold run).

    >>> print(escape_inline("walls *x* | [1](y)"), escape_inline("two\\nlines"))
    walls \\*x\\* \\| \\[1\\](y) two lines
    """
    return _LINE_BREAK.sub(" ", _escape_markup(value))


def link_target(path: str | PurePath) -> str:
    """A relative path as a link target: each character a URL or Markdown would read as
    something else (space, ``(``, ``)``, ``<``, ``%``, a line break…) percent-encoded, so
    ``pictures/eval-open.png`` stays as it is.

    >>> print(link_target("pictures/eval-a (b)|c.png"))
    pictures/eval-a%20%28b%29%7Cc.png
    """
    text = path.as_posix() if isinstance(path, PurePath) else str(path)
    return quote(text, safe="/")


def link(text: object, target: str | PurePath) -> Markdown:
    """A Markdown link: ``text`` escaped (:func:`escape_inline`), ``target`` encoded
    (:func:`link_target`).

    >>> print(link("steps/a]b.csv", "steps/a]b.csv"))
    [steps/a\\]b.csv](steps/a%5Db.csv)
    """
    return Markdown(f"[{escape_inline(text)}]({link_target(target)})")


def image(alt: object, target: str | PurePath) -> Markdown:
    """A Markdown picture: ``alt`` escaped, ``target`` encoded, as :func:`link`.

    >>> print(image("eval-eval_open", "pictures/eval-eval_open.png"))
    ![eval-eval_open](pictures/eval-eval_open.png)
    """
    return Markdown("!" + link(alt, target))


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
