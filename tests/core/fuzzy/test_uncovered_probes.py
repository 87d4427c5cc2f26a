"""``uncovered()`` probes the edges, the corners and their middles, and no more: a gap
narrower than the float step next to a corner (``(x - a) / (b - a)`` underflowing to 0 a few
subnormals above ``a``) goes unseen, by design (docs/fuzzy.md, ``uncovered()``). Probing those
subnormals too (cf695b0) refused partitions that cover every distance reading and gave a
stored turn partition a ``turn_gap``, which switches its snapshots off."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.fuzzy import defaults
from service.core.fuzzy.terms import Trapezoid
from service.core.fuzzy.variables import LinguisticVariable
from service.core.knowledge import KBConfig, KnowledgeBase
from service.core.percepts import SENSOR_MAX

TINY = 5e-324
"""The smallest subnormal float."""


def _corners(names: tuple[str, ...]) -> dict[str, list[float]]:
    return {t: list(c) for t, c in defaults.angle_corners(names).items()}


def test_a_distance_partition_covering_every_reading_is_accepted() -> None:
    """VF a vertical edge at 0 beside SF rising from 0: 5e-324 reads 0 in both, but no reading
    (an integer 0..1023) is there; ``check_membership`` (POST /kbs) refused it."""
    distance = {t: list(c) for t, c in defaults.DISTANCE_CORNERS.items()}
    distance["VF"] = [-1, 0, 0, 0]
    distance["SF"] = [0, 150, 240, 320]
    space = KnowledgeBase(KBConfig(membership={"distance": distance})).space
    space.check_membership()
    variable = space.distance[0]
    assert variable.uncovered() is None
    assert all(max(variable.fuzzify(r).values()) > 0.0 for r in range(SENSOR_MAX + 1))


def test_a_stored_turn_partition_keeps_no_gap_and_its_snapshots() -> None:
    """TFW ending at 0 beside TSL rising from 0 to 20, as the previous release accepted and
    stored: ``turn_gap`` was 5e-324, which switches the knowledge base's snapshots off (its
    whole log replayed at every start)."""
    turn = _corners(defaults.TURN_TERMS)
    turn["TFW"] = [-15, -5, 0, 0]
    turn["TSL"] = [0, 20, 40, 55]
    stored = KBConfig.from_stored({"membership": {"turn": turn}})
    space = KnowledgeBase(stored).space
    assert space.turn_gap is None
    space.check_membership()


def test_a_goal_partition_with_such_a_sliver_is_accepted_as_before() -> None:
    """The same shape in GRL: accepted, as at a336061 (a goal angle within 5e-324 of a corner
    does not occur in practice)."""
    grl = _corners(defaults.GRL_TERMS)
    grl["FR"] = [-15, -5, 0, 0]
    grl["SL"] = [0, 20, 40, 55]
    KnowledgeBase(KBConfig(membership={"GRL": grl})).space.check_membership()


def test_a_real_gap_is_still_found() -> None:
    """A gap wider than a float step, between two corners, is reported at its middle or edge."""
    v = LinguisticVariable("x", 0, 5, [Trapezoid("N", -1, -1, 0, 1), Trapezoid("F", 2, 3, 5, 5)])
    gap = v.uncovered()
    assert gap is not None
    assert 1.0 <= gap <= 2.0
    assert max(v.fuzzify(gap).values()) == 0.0


@st.composite
def reading_partitions(draw: st.DrawFn) -> LinguisticVariable:
    """Two to four trapezoids with integer corners around the reading range, vertical edges
    among them."""
    terms = []
    for k in range(draw(st.integers(2, 4))):
        a, b, c, d = sorted(draw(st.lists(st.integers(-5, 1030), min_size=4, max_size=4)))
        if a == d:
            d = a + 1
        terms.append(Trapezoid(f"T{k}", a, b, c, d))
    return LinguisticVariable("D", 0, SENSOR_MAX, terms)


@settings(max_examples=150, deadline=None)
@given(reading_partitions())
def test_uncovered_is_none_only_when_every_reading_is_covered(
    variable: LinguisticVariable,
) -> None:
    """Property: a gap reported is one (every term reads 0 there, inside the universe), and a
    partition with none leaves no integer reading at 0 in every term."""
    gap = variable.uncovered()
    if gap is not None:
        assert 0 <= gap <= SENSOR_MAX
        assert max(variable.fuzzify(gap).values()) == 0.0
        return
    rows = variable.fuzzify_array(list(range(SENSOR_MAX + 1)))
    assert (rows.max(axis=1) > 0.0).all()
