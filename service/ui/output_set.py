"""The aggregated output fuzzy set of a decision and its centroid, drawn as SVG (§7.7, eq 7.9-7.11).

A fuzzy decision clips every output term at its activation (the max over the fired rules that
name it, Mamdani aggregation, eq 7.9) and takes the union ``μ(x) = max_j min(h_j, T_j(x))``.
The ±180° seam policy may silence the terms of one end first (``service.core.fuzzy.seam``); the
drawing shows what was defuzzified and marks silenced terms. The x axis runs from +180° (turn
left) on the left to −180° (turn right) on the right, so the picture reads like the robot's view.

>>> from service.core.fuzzy.defaults import turn_variable
>>> s = aggregate(turn_variable(), {"TSL": 0.8})
>>> s.membership(30.0), round(s.centroid, 6)
(0.8, 30.0)
>>> "centroid 30.0°" in output_set_svg(s, turn=30.0)
True
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from html import escape

from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid
from service.core.fuzzy.geometry import OutputGeometry
from service.core.fuzzy.seam import DEFAULT_SEAM, SeamPolicy, apply_seam_policy, check_seam
from service.core.fuzzy.variables import LinguisticVariable

WIDTH = 720
HEIGHT = 260
MARGIN_LEFT = 44
MARGIN_RIGHT = 16
MARGIN_TOP = 30
MARGIN_BOTTOM = 48


@dataclass(frozen=True)
class AggregatedSet:
    """The clipped union of the output terms for one decision."""

    output: LinguisticVariable
    activation: dict[str, float]  # as recorded: per term, max strength of the rules naming it
    effective: dict[str, float]  # after the seam policy: what was defuzzified
    silenced: tuple[str, ...]  # active terms the seam policy set to zero
    centroid: float | None  # exact centre of gravity of the effective set (eq 7.10)
    area_weighted: float | None  # the thesis's fast form (eq 7.11)

    def membership(self, x: float) -> float:
        """``μ(x) = max_j min(h_j, T_j(x))`` of the effective activations."""
        best = 0.0
        for term in self.output.terms:
            h = self.effective.get(term.name, 0.0)
            if h > 0.0:
                best = max(best, min(h, term.membership(x)))
        return best

    def breakpoints(self, step: float = 0.5) -> list[float]:
        """x values where the set's outline may bend: a fine grid, every corner and clip point."""
        lo, hi = self.output.minimum, self.output.maximum
        count = max(2, int((hi - lo) / step) + 1)
        xs = {lo + (hi - lo) * i / (count - 1) for i in range(count)}
        for term in self.output.terms:
            a, b, c, d = term.corners
            xs.update(v for v in (a, b, c, d) if lo <= v <= hi)
            h = self.effective.get(term.name, 0.0)
            if 0.0 < h < 1.0:
                if b > a:
                    xs.add(a + h * (b - a))
                if d > c:
                    xs.add(d - h * (d - c))
        return sorted(x for x in xs if lo <= x <= hi)

    def outline(self, step: float = 0.5) -> list[tuple[float, float]]:
        """``(x, μ(x))`` along the universe, in increasing x."""
        return [(x, self.membership(x)) for x in self.breakpoints(step)]


def aggregate(
    output: LinguisticVariable,
    activation: Mapping[str, float],
    seam: SeamPolicy = DEFAULT_SEAM,
) -> AggregatedSet:
    """The aggregated set of ``activation`` (term → strength in [0, 1]) under ``seam``.

    ValueError names a term the output does not have or a strength outside [0, 1].

    >>> from service.core.fuzzy.defaults import turn_variable
    >>> s = aggregate(turn_variable(), {"TLB": 1.0, "TRB": 0.6})
    >>> s.silenced, round(s.centroid, 1) > 90
    (('TRB',), True)
    >>> aggregate(turn_variable(), {"XX": 0.5})
    Traceback (most recent call last):
    ...
    ValueError: activation names a term 'XX' that the output variable 'turn' does not have
    """
    names = output.term_names
    h: list[float] = []
    for name in activation:
        if name not in names:
            raise ValueError(
                f"activation names a term {name!r} that the output variable "
                f"{output.name!r} does not have"
            )
    for name in names:
        value = float(activation.get(name, 0.0))
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"activation of {name!r} must lie in [0, 1], got {value}")
        h.append(value)
    geometry = OutputGeometry(output)
    effective = apply_seam_policy(geometry, h, check_seam(seam))
    silenced = tuple(n for n, a, e in zip(names, h, effective, strict=True) if a > 0.0 and e == 0.0)
    return AggregatedSet(
        output=output,
        activation={n: v for n, v in zip(names, h, strict=True) if v > 0.0},
        effective={n: v for n, v in zip(names, effective, strict=True) if v > 0.0},
        silenced=silenced,
        # None where the exact centroid would overflow in floats; eq 7.11 is computed in
        # scaled units where its plain products would (OutputGeometry), so it always answers
        centroid=None if geometry.exact_overflow() else Centroid().crisp(geometry, effective),
        area_weighted=AreaWeightedCentroid().crisp(geometry, effective),
    )


def _fmt(v: float) -> str:
    return f"{v:.1f}"


class _Plot:
    """Maps universe x (reversed: maximum on the left) and membership y to SVG pixels."""

    def __init__(self, lo: float, hi: float) -> None:
        self.lo, self.hi = lo, hi
        self.w = WIDTH - MARGIN_LEFT - MARGIN_RIGHT
        self.h = HEIGHT - MARGIN_TOP - MARGIN_BOTTOM

    def px(self, x: float) -> float:
        return MARGIN_LEFT + (self.hi - x) / (self.hi - self.lo) * self.w

    def py(self, mu: float) -> float:
        return MARGIN_TOP + (1.0 - mu) * self.h

    def points(self, pts: list[tuple[float, float]]) -> str:
        return " ".join(f"{_fmt(self.px(x))},{_fmt(self.py(y))}" for x, y in pts)


def _signed(v: float) -> str:
    """A tick value with a true minus sign, as the captions write it.

    >>> _signed(-45.0), _signed(90.0)
    ('−45', '90')
    """
    return f"{v:g}".replace("-", "−")


def _ticks(lo: float, hi: float) -> list[float]:
    span = hi - lo
    step = 45.0 if span >= 180 else span / 8
    first = lo - (lo % step) if lo % step else lo
    out: list[float] = []
    v = first
    while v <= hi + 1e-9:
        if v >= lo - 1e-9:
            out.append(round(v, 6))
        v += step
    return out


def _frame(plot: _Plot, name: str, y_label: str | None = None) -> list[str]:
    """Both axes and their ticks, the turn directions under the x axis, the y axis's name
    (written along it) if given."""
    x0, x1 = plot.px(plot.hi), plot.px(plot.lo)
    parts: list[str] = []
    if y_label is not None:
        y = _fmt(plot.py(0.5))
        parts.append(
            f'<text x="12" y="{y}" text-anchor="middle" fill="#555555" '
            f'transform="rotate(-90 12 {y})">{escape(y_label)}</text>'
        )
    parts.append(
        f'<line class="axis" x1="{_fmt(x0)}" y1="{_fmt(plot.py(0))}" x2="{_fmt(x1)}" '
        f'y2="{_fmt(plot.py(0))}" stroke="#333333"/>'
    )
    parts.append(
        f'<line class="axis" x1="{_fmt(x0)}" y1="{_fmt(plot.py(0))}" x2="{_fmt(x0)}" '
        f'y2="{_fmt(plot.py(1))}" stroke="#333333"/>'
    )
    for mu in (0.0, 0.5, 1.0):
        parts.append(
            f'<text x="{_fmt(x0 - 6)}" y="{_fmt(plot.py(mu) + 4)}" text-anchor="end">{mu:g}</text>'
        )
    for v in _ticks(plot.lo, plot.hi):
        x = plot.px(v)
        parts.append(
            f'<line x1="{_fmt(x)}" y1="{_fmt(plot.py(0))}" x2="{_fmt(x)}" '
            f'y2="{_fmt(plot.py(0) + 4)}" stroke="#333333"/>'
        )
        parts.append(
            f'<text x="{_fmt(x)}" y="{_fmt(plot.py(0) + 16)}" text-anchor="middle">'
            f"{_signed(v)}°</text>"
        )
    parts.append(
        f'<text x="{_fmt(x0)}" y="{HEIGHT - 8}" text-anchor="start">← turn left (+)</text>'
        f'<text x="{_fmt((x0 + x1) / 2)}" y="{HEIGHT - 8}" text-anchor="middle">'
        f"{escape(name)} (degrees)</text>"
        f'<text x="{_fmt(x1)}" y="{HEIGHT - 8}" text-anchor="end">turn right (−) →</text>'
    )
    return parts


def output_set_svg(s: AggregatedSet, turn: float | None = None, title: str | None = None) -> str:
    """The terms (thin outlines), the aggregated set (filled), its centroid and the answered turn.

    ``turn`` is the turn the service answered; it is drawn only where it differs visibly from the
    recomputed centroid (e.g. a knowledge base using the area-weighted form).
    """
    out = s.output
    plot = _Plot(out.minimum, out.maximum)
    label = title or f"aggregated output set of {out.name}"
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="output-set" role="img" '
        f'width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" '
        f'font-family="sans-serif" font-size="11">',
        f"<title>{escape(label)}</title>",
        f'<rect x="0" y="0" width="{WIDTH}" height="{HEIGHT}" fill="#ffffff"/>',
    ]
    parts.extend(_frame(plot, out.name))
    for term in out.terms:
        a, b, c, d = (min(max(v, out.minimum), out.maximum) for v in term.corners)
        pts = [(a, term.membership(a)), (b, 1.0), (c, 1.0), (d, term.membership(d))]
        silenced = term.name in s.silenced
        cls = "term silenced" if silenced else "term"
        dash = ' stroke-dasharray="2 3"' if silenced else ' stroke-dasharray="4 3"'
        parts.append(
            f'<polyline class="{cls}" data-term="{escape(term.name)}" fill="none" '
            f'stroke="#8a8a8a"{dash} points="{plot.points(pts)}"/>'
        )
        centre = (b + c) / 2
        h = s.activation.get(term.name, 0.0)
        mark = f" {h:.2f}" if h > 0 else ""
        mark += " (silenced)" if silenced else ""
        weight = ' font-weight="bold"' if term.name in s.effective else ""
        parts.append(
            f'<text class="term-label" x="{_fmt(plot.px(centre))}" y="{MARGIN_TOP - 12}" '
            f'text-anchor="middle"{weight}>{escape(term.name)}{escape(mark)}</text>'
        )
    if s.effective:
        outline = s.outline()
        area = [(out.minimum, 0.0), *outline, (out.maximum, 0.0)]
        parts.append(
            f'<polygon class="aggregated" fill="#4a90d9" fill-opacity="0.45" stroke="#1f5f9f" '
            f'stroke-width="1.5" points="{plot.points(area)}"/>'
        )
    if s.centroid is not None:
        x = plot.px(s.centroid)
        parts.append(
            f'<line class="centroid" x1="{_fmt(x)}" y1="{_fmt(plot.py(0))}" x2="{_fmt(x)}" '
            f'y2="{_fmt(plot.py(1.0))}" stroke="#c0392b" stroke-width="2"/>'
            f'<text class="centroid-label" x="{_fmt(x + 4)}" y="{_fmt(plot.py(0.93))}" '
            f'fill="#c0392b">centroid {s.centroid:.1f}°</text>'
        )
    if turn is not None and (s.centroid is None or abs(turn - s.centroid) > 0.05):
        x = plot.px(turn)
        parts.append(
            f'<line class="answered" x1="{_fmt(x)}" y1="{_fmt(plot.py(0))}" x2="{_fmt(x)}" '
            f'y2="{_fmt(plot.py(1.0))}" stroke="#1d7a43" stroke-width="2" '
            f'stroke-dasharray="5 3"/>'
            f'<text class="answered-label" x="{_fmt(x + 4)}" y="{_fmt(plot.py(0.8))}" '
            f'fill="#1d7a43">answered {turn:.1f}°</text>'
        )
    parts.append("</svg>")
    return "".join(parts)


def whole_percents(shares: Mapping[str, float]) -> dict[str, int]:
    """Shares (summing to 1) as whole percents summing to 100: each rounded down, the points
    left given to the largest remainders (three thirds read 34, 33, 33, not 33, 33, 33).

    >>> whole_percents({"a": 1 / 3, "b": 1 / 3, "c": 1 / 3})
    {'a': 34, 'b': 33, 'c': 33}
    >>> whole_percents({"L": 0.75, "FL": 0.25})
    {'L': 75, 'FL': 25}
    """
    floors = {k: int(v * 100) for k, v in shares.items()}
    left = 100 - sum(floors.values()) if shares else 0
    by_remainder = sorted(shares, key=lambda k: -(shares[k] * 100 - floors[k]))
    for k in by_remainder[: max(0, left)]:
        floors[k] += 1
    return floors


def crisp_choice_svg(
    angles: Mapping[str, float],
    frequencies: Mapping[str, float],
    chosen: str | None,
    name: str = "turn",
) -> str:
    """A crisp decision (§5.8): a bar at each class's turn angle, as high as the class's chance
    of being drawn (its frequency tag over the leaf's), the drawn class filled dark.

    >>> svg = crisp_choice_svg({"F": 0.0, "L": 90.0}, {"F": 0.25, "L": 0.75}, "L")
    >>> "L 75%" in svg, 'class="bar chosen" data-class="L"' in svg
    (True, True)
    """
    plot = _Plot(-180.0, 180.0)
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" class="crisp-choice" role="img" '
        f'width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" '
        f'font-family="sans-serif" font-size="11">',
        "<title>chance of each class being drawn</title>",
        f'<rect x="0" y="0" width="{WIDTH}" height="{HEIGHT}" fill="#ffffff"/>',
        *_frame(plot, name, "chance"),
    ]
    drawn = {c: f for c, f in frequencies.items() if f > 0 and c in angles}
    total = sum(drawn.values())
    drawn = {c: f / total for c, f in drawn.items()}
    percent = whole_percents(drawn)
    for cls, share in drawn.items():
        x, top = plot.px(angles[cls]), plot.py(share)
        kind, fill, weight = (
            ("bar chosen", "#1f5f9f", ' font-weight="bold"')
            if cls == chosen
            else ("bar", "#a9c6e8", "")
        )
        parts.append(
            f'<rect class="{kind}" data-class="{escape(cls)}" x="{_fmt(x - 9)}" '
            f'y="{_fmt(top)}" width="18" height="{_fmt(plot.py(0) - top)}" fill="{fill}" '
            f'stroke="#1f5f9f"/><text class="bar-label" x="{_fmt(x)}" y="{_fmt(top - 5)}" '
            f'text-anchor="middle"{weight}>{escape(cls)} {percent[cls]}%</text>'
        )
    parts.append("</svg>")
    return "".join(parts)
