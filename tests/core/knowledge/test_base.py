"""KnowledgeBase: decide / learn / unlearn, worlds, propagation, order independence."""

from __future__ import annotations

import csv
import random
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.knowledge.wall_following import moved_forward
from service.core.percepts import Percept, Point, Pose
from service.core.reward import Outcome, cost

APPENDIX_C = Path(__file__).resolve().parents[2] / "data" / "appendix_c_w2.csv"
CLEAR = (0, 0, 0, 0, 0, 0)


def appendix_c() -> list[tuple[dict[str, str], str]]:
    with APPENDIX_C.open() as f:
        return [
            ({k: v for k, v in row.items() if k != "turn"}, row["turn"])
            for row in csv.DictReader(f)
        ]


def test_table_7_5_through_the_knowledge_base() -> None:
    # DESIGN §3.6: the entropy tree of Appendix C tests D2 at the root and classifies
    # Table 7.4(b) (SF, VF, SF, SC, VF, VF, SL) as TLB. Table 7.4's GRL is -30 in the thesis's
    # sign convention; here the goal on that side is +30 (mirrored), which reads SL as printed.
    kb = KnowledgeBase()
    kb.learn_vectors(2, appendix_c())
    assert kb.tree_json(2)["root"]["test"]["attribute"] == "D2"
    percept = Percept((220, 120, 180, 310, 102, 110), 30.0)
    assert kb.world_of_percept(percept) == 2
    d = kb.decide(percept)
    assert (d.world, d.knowledge_world, d.propagated, d.explore) == (2, 2, False, False)
    strongest = max(d.fired_rules, key=lambda r: r.strength)
    assert strongest.classes == {"TLB": 1.0}
    assert "D2 is not VF" in strongest.text
    assert d.term == "TLB"
    assert d.turn is not None
    assert d.turn > 90


def test_empty_kb_says_explore() -> None:
    d = KnowledgeBase().decide(Percept(CLEAR, 10.0))
    assert d.explore
    assert d.explore_reason == "no_knowledge"
    assert d.turn is None
    assert d.knowledge_world is None


def test_useful_experiences_grow_the_tree_useless_are_forgotten() -> None:
    kb = KnowledgeBase()
    p = Percept(CLEAR, 30.0)
    r1 = kb.learn(Experience(p, "TSL", useful=True))
    r2 = kb.learn(Experience(p, "TRB", useful=False))
    assert (r1.learned, r1.world, r1.version, r1.examples) == (True, 0, 1, 1)
    assert (r2.accepted, r2.learned, r2.useful, r2.version, r2.examples) == (
        True,
        False,
        False,
        2,
        1,
    )
    assert kb.version(0) == 2
    assert kb.decide(p).term == "TSL"


def test_usefulness_from_cost_and_outcome() -> None:
    kb = KnowledgeBase()
    p = Percept(CLEAR, 0.0)
    assert kb.learn(Experience(p, 0.0, cost=0.0)).learned
    assert not kb.learn(Experience(p, 0.0, cost=-0.1)).learned
    towards = Outcome(Pose(0, 0, 0), Pose(0.1, 0, 0), Point(1, 0))
    away = Outcome(Pose(0, 0, 180), Pose(-0.1, 0, 180), Point(1, 0))
    r = kb.learn(Experience(p, "TFW", outcome=towards))
    assert r.learned
    assert r.cost == pytest.approx(1.0)
    assert not kb.learn(Experience(p, "TFW", outcome=away)).learned
    collided = Outcome(Pose(0, 0, 0), Pose(0.1, 0, 0), Point(1, 0), collided=True)
    assert not kb.learn(Experience(p, "TFW", outcome=collided)).learned


def test_experience_needs_exactly_one_assessment() -> None:
    p = Percept(CLEAR, 0.0)
    with pytest.raises(ValueError, match="exactly one of useful, cost, outcome; got useful, cost"):
        Experience(p, "TFW", useful=True, cost=1.0)
    with pytest.raises(ValueError, match="got none"):
        Experience(p, "TFW")
    with pytest.raises(ValueError, match=r"action as a turn must lie in \[-180, 180\]"):
        Experience(p, 200.0, useful=True)


def test_unknown_action_changes_nothing() -> None:
    kb = KnowledgeBase()
    with pytest.raises(ValueError, match="action 'UP' is not a class"):
        kb.learn(Experience(Percept(CLEAR, 0.0), "UP", useful=True))
    assert kb.version(0) == 0
    assert kb.worlds() == ()


def test_propagation_uses_lower_worlds_and_says_so() -> None:
    kb = KnowledgeBase()
    kb.learn(Experience(Percept(CLEAR, 30.0), "TSL", useful=True))
    p = Percept((0, 0, 300, 0, 400, 0), 30.0)  # w2
    d = kb.decide(p)
    assert (d.world, d.knowledge_world, d.propagated, d.term) == (2, 0, True, "TSL")
    assert d.fired_rules[0].rule_id.startswith("w0:")
    assert d.version == kb.version(0)
    # w2 gets knowledge of its own: it is used first
    kb.learn(Experience(p, "TRI", useful=True))
    d2 = kb.decide(p)
    assert (d2.knowledge_world, d2.propagated, d2.term) == (2, False, "TRI")


def test_evidence_for_propagated_rules_is_not_recorded() -> None:
    kb = KnowledgeBase()
    kb.learn(Experience(Percept(CLEAR, 30.0), "TSL", useful=True))
    p = Percept((0, 0, 300, 0, 400, 0), 30.0)
    d = kb.decide(p)
    kb.learn(Experience(p, "TSL", useful=False, fired_rules=d.fired_rule_ids))
    assert all(r.harmful == 0 for r in kb.rules(0))
    assert kb.version(0) == 1  # the w2 experience was an event of w2 only
    assert kb.version(2) == 1


def test_wall_side_makes_a_w4_experience_with_its_own_usefulness() -> None:
    kb = KnowledgeBase()
    p = Percept((900, 600, 0, 0, 0, 0), -170.0, wall_side="LE")
    along = Outcome(
        Pose(0, 0, 0), Pose(0.05, 0, 0), Point(-1, 0.1), sensors_after=(600, 300, 0, 0, 0, 0)
    )
    exp = Experience(p, "TFW", outcome=along)
    assert kb.world_of_experience(exp) == 4
    r = kb.learn(exp)
    assert r.world == 4
    assert r.learned  # eq 4.9 alone would call it harmful
    assert r.cost is not None
    assert r.cost < 0


def test_oscillating_robot_switches_to_w4() -> None:
    kb = KnowledgeBase()
    wall = (0, 150, 900, 900, 150, 0)
    goal = Point(1.0, 0.0)
    for i in range(8):
        p = Percept(wall, 0.0, robot_id="r1")
        stay = (
            Outcome(Pose(0, 0, 0), Pose(0.001, 0, 0), goal)
            if i % 2
            else Outcome(Pose(0.001, 0, 0), Pose(0, 0, 0), goal)
        )
        kb.learn(Experience(p, 45.0 if i % 2 else -45.0, outcome=stay))
    d = kb.decide(Percept(wall, 0.0, robot_id="r1"))
    assert d.world == 4
    assert d.wall_side in ("LE", "RI")
    other = kb.decide(Percept(wall, 0.0, robot_id="r2"))
    assert other.world == 2
    assert other.wall_side is None
    # the way to the goal clears: back to the sensor world
    done = kb.decide(Percept((900, 600, 0, 0, 0, 0), -10.0, robot_id="r1", wall_side=d.wall_side))
    assert done.world == 1
    assert done.wall_side is None


def test_unlearn_is_the_inverse_of_learn() -> None:
    p1 = Percept((0, 0, 300, 0, 0, 0), 30.0)
    p2 = Percept((0, 0, 300, 300, 0, 0), -30.0)
    p3 = Percept((0, 300, 0, 0, 0, 0), 0.0)
    kb0 = KnowledgeBase()
    kb0.learn(Experience(p1, "TSL", useful=True))
    rid = kb0.decide(p1).fired_rule_ids
    a = Experience(p1, "TSL", useful=True)
    b = Experience(p2, "TRI", useful=True, fired_rules=rid)
    c = Experience(p3, "TLE", useful=False, fired_rules=rid)
    kb1, kb2 = KnowledgeBase(), KnowledgeBase()
    for e in (a, b, c):
        kb1.learn(e)
    result = kb1.unlearn(b)
    assert result.version == 4
    for e in (a, c):
        kb2.learn(e)
    assert kb1.world_to_json(1)["tree"] == kb2.world_to_json(1)["tree"]
    assert kb1.world_to_json(1)["records"] == kb2.world_to_json(1)["records"]
    assert kb1.rules_json(1)["rules"] == kb2.rules_json(1)["rules"]
    assert (kb1.version(1), kb2.version(1)) == (4, 2)
    with pytest.raises(ValueError, match="never"):
        kb1.unlearn(b)
    assert kb1.version(1) == 4


def _experiences(seed: int, n: int) -> list[Experience]:
    rng = random.Random(seed)
    terms = ("TLB", "TLE", "TSL", "TFW", "TSR", "TRI", "TRB")
    out = []
    for _ in range(n):
        sensors = tuple(rng.choice((0, 0, 0, 150, 300, 600, 900)) for _ in range(6))
        p = Percept(sensors, rng.choice((-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0)))
        out.append(Experience(p, rng.choice(terms), useful=rng.random() < 0.8))
    return out


def test_order_independence() -> None:
    exps = _experiences(1, 150)
    # give the later experiences rule evidence from a KB trained on the first half
    teacher = KnowledgeBase()
    for e in exps[:75]:
        teacher.learn(e)
    tagged = exps[:75] + [
        Experience(
            e.percept,
            e.action,
            useful=e.useful,
            fired_rules=teacher.decide(e.percept).fired_rule_ids,
        )
        for e in exps[75:]
    ]
    docs = []
    for seed in (0, 1, 2):
        order = list(tagged)
        random.Random(seed).shuffle(order)
        kb = KnowledgeBase(KBConfig(cv_folds=5))
        for e in order:
            kb.learn(e)
        docs.append((kb.to_json(), [kb.rules_text(w) for w in range(5)]))
    assert docs[0] == docs[1] == docs[2]
    assert any(d["records"] for d in docs[0][0]["worlds"].values())


def test_serialization_round_trip() -> None:
    kb = KnowledgeBase(KBConfig(seed=5), name="lab")
    for e in _experiences(2, 80):
        kb.learn(e)
    doc = kb.to_json()
    again = KnowledgeBase.from_json(doc)
    assert again.to_json() == doc
    assert again.name == "lab"
    for e in _experiences(3, 20):
        assert again.decide(e.percept) == kb.decide(e.percept)
    assert again.content_hash(2) == kb.content_hash(2)
    fresh = KnowledgeBase()
    fresh.load_world(2, kb.world_to_json(2))
    assert fresh.world_to_json(2) == kb.world_to_json(2)
    with pytest.raises(ValueError, match="format must be 'fdt-kb'"):
        KnowledgeBase.from_json({"format": "x"})


def test_summaries_cover_every_world() -> None:
    kb = KnowledgeBase(KBConfig(cv_folds=5))
    for e in _experiences(4, 60):
        kb.learn(e)
    summaries = kb.summaries()
    assert [s.world for s in summaries] == [0, 1, 2, 3, 4]
    assert summaries[4].examples == 0
    assert summaries[4].version == 0
    assert kb.worlds() == tuple(sorted(w for w in range(4) if kb.version(w)))
    busy = max(summaries, key=lambda s: s.examples)
    assert busy.cv_accuracy is not None
    assert busy.leaves == len(kb.rules(busy.world))


def test_w4_knowledge_is_used_with_the_echoed_wall_side() -> None:
    kb = KnowledgeBase()
    wall_left = (900, 600, 0, 0, 0, 0)
    kb.learn(Experience(Percept(wall_left, 120.0, wall_side="LE"), "TFW", useful=True))
    d = kb.decide(Percept(wall_left, 120.0, wall_side="LE"))
    assert (d.world, d.knowledge_world, d.wall_side, d.term) == (4, 4, "LE", "TFW")
    assert d.fuzzified["WallLoc"] == {"LE": 1.0, "RI": 0.0}
    assert d.fired_rules[0].rule_id.startswith("w4:")


def test_area_weighted_defuzzifier_is_eq_7_11() -> None:
    from service.core.fuzzy.defuzzifiers import AreaWeightedCentroid, Centroid
    from service.core.fuzzy.geometry import OutputGeometry

    vectors = [({"GRL": "SL"}, "TSL"), ({"GRL": "SL"}, "TFW")]
    exact, fast = KnowledgeBase(), KnowledgeBase(KBConfig(defuzzifier="area_weighted"))
    for kb in (exact, fast):
        kb.learn_vectors(0, vectors)
    p = Percept(CLEAR, 30.0)
    g = OutputGeometry(exact.space.turn)
    h = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    assert exact.decide(p).turn == pytest.approx(Centroid().crisp(g, h))
    assert fast.decide(p).turn == pytest.approx(AreaWeightedCentroid().crisp(g, h))
    assert exact.decide(p).turn != pytest.approx(fast.decide(p).turn)


def test_learn_vectors_validates_every_vector_first() -> None:
    kb = KnowledgeBase()
    with pytest.raises(ValueError, match=r"vectors\[1\].GRL: 'UP' is not a value of GRL"):
        kb.learn_vectors(0, [({"GRL": "SL"}, "TSL"), ({"GRL": "UP"}, "TSL")])
    assert kb.version(0) == 0


@settings(max_examples=15, deadline=None)
@given(st.permutations(list(range(24))))
def test_any_order_gives_the_same_knowledge_base(order: list[int]) -> None:
    exps = _experiences(9, 24)
    rid = "w1:00000000"
    exps = [
        Experience(e.percept, e.action, useful=e.useful, fired_rules=(rid,)) if i % 3 == 0 else e
        for i, e in enumerate(exps)
    ]
    a, b = KnowledgeBase(KBConfig(cv_folds=3)), KnowledgeBase(KBConfig(cv_folds=3))
    for e in exps:
        a.learn(e)
    for i in order:
        b.learn(exps[i])
    assert a.to_json() == b.to_json()


GAPPED_DISTANCE = {
    "VF": (0, 0, 100, 200),
    "SF": (300, 350, 400, 450),
    "SC": (400, 450, 500, 550),
    "CL": (500, 550, 650, 800),
    "VC": (650, 800, 1023, 1023),
}
"""A distance partition with a gap (200..300: no term at all). Before the fix a path that
tested such a reading on a false branch fired at strength 0, and was listed as fired."""
_terms = st.sampled_from(("VF", "SF", "SC", "CL", "VC"))
_grl = st.sampled_from(("LB", "LE", "SL", "FR", "SR", "RI", "RB"))
_labels = st.sampled_from(("TLB", "TLE", "TSL", "TFW", "TSR", "TRI", "TRB"))


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.tuples(st.tuples(*[_terms] * 6, _grl), _labels), min_size=1, max_size=40),
    st.lists(
        st.tuples(st.tuples(*[st.integers(0, 1023)] * 6), st.floats(-179.9, 180)),
        min_size=1,
        max_size=6,
    ),
)
@pytest.mark.parametrize(
    "config",
    [
        KBConfig(),
        KBConfig(consequents="frequency", output_policy="largest_mode"),
        KBConfig(output_policy="largest_mode"),
        KBConfig(membership={"distance": GAPPED_DISTANCE}),
    ],
    ids=["thesis", "frequency+largest_mode", "largest_mode", "gapped partition"],
)
def test_fuzzy_decide_agrees_with_the_fuzzy_engine(config, data, percepts) -> None:  # type: ignore[no-untyped-def]
    features = ("D0", "D1", "D2", "D3", "D4", "D5", "GRL")
    kb = KnowledgeBase(config)
    kb.learn_vectors(3, [(dict(zip(features, v, strict=True)), y) for v, y in data])
    engine = kb.fuzzy_engine(3)
    for sensors, angle in percepts:
        d = kb.decide(Percept(sensors, angle))
        if d.knowledge_world != 3:
            continue
        values = {**{f"D{i}": float(v) for i, v in enumerate(sensors)}, "GRL": angle}
        inference = engine.infer(values)
        assert d.turn is not None
        assert d.turn == pytest.approx(inference.output, abs=1e-9)
        assert d.activation == pytest.approx(
            {t: h for t, h in inference.activation.items() if h > 0.0}
        )
        assert d.term == kb.space.turn_label(d.turn)
        names = [r.id for r in kb.rules(3)]
        assert [r.rule_id for r in d.fired_rules] == [names[i] for i in inference.fired]


def test_learn_policy_new_learns_explored_and_borrowed_actions_only() -> None:
    kb = KnowledgeBase(KBConfig(learn_policy="new"))
    p = Percept(CLEAR, 30.0)
    first = kb.learn(Experience(p, "TSL", useful=True))  # explored: no rule fired
    assert first.learned
    assert kb.summary(0, exact=False).examples == 1
    d = kb.decide(p)
    followed = kb.learn(Experience(p, "TSL", useful=True, fired_rules=d.fired_rule_ids))
    assert followed.useful
    assert not followed.learned
    assert kb.summary(0, exact=False).examples == 1
    assert kb.rules(0)[0].useful == 1
    # a w1 percept decided by w0's knowledge (propagation) is new knowledge for w1
    q = Percept((0, 0, 300, 0, 0, 0), 30.0)
    borrowed = kb.decide(q)
    assert borrowed.knowledge_world == 0
    r = kb.learn(Experience(q, "TSL", useful=True, fired_rules=borrowed.fired_rule_ids))
    assert r.world == 1
    assert r.learned
    # unlearn stays the exact inverse
    before = kb.to_json()
    e = Experience(p, "TFW", useful=True, fired_rules=d.fired_rule_ids)
    kb.learn(e)
    kb.unlearn(e)
    after = kb.to_json()
    for doc in (before, after):
        for w in doc["worlds"].values():
            w.pop("version")
    assert before == after


def test_a_mostly_useful_rule_is_not_over_general() -> None:
    kb = KnowledgeBase()
    p = Percept(CLEAR, 30.0)
    kb.learn(Experience(p, "TSL", useful=True))
    rid = kb.decide(p).fired_rule_ids
    for i in range(40):
        kb.learn(Experience(p, "TSL", useful=i % 10 != 0, fired_rules=rid))
    rule = kb.rules(0)[0]
    assert (rule.useful, rule.harmful) == (36, 4)
    assert not rule.over_general  # useful share 0.9 > over_general_max_useful_share 0.8
    assert not kb.decide(p).explore
    mixed = KnowledgeBase(KBConfig(over_general_max_useful_share=0.95))
    mixed.learn(Experience(p, "TSL", useful=True))
    for i in range(40):
        mixed.learn(Experience(p, "TSL", useful=i % 10 != 0, fired_rules=rid))
    assert mixed.rules(0)[0].over_general


def test_a_near_miss_is_not_useful() -> None:
    step = {"before": Pose(0, 0, 0), "after": Pose(0.006, 0, 0), "goal": Point(1, 0)}
    close = Outcome(**step, sensors_after=(0, 0, 950, 940, 0, 0))  # type: ignore[arg-type]
    p = Percept((0, 0, 600, 600, 0, 0), 0.0)
    thesis = KnowledgeBase()
    assert thesis.learn(Experience(p, "TFW", outcome=close)).useful  # eq 4.10 alone
    careful = KnowledgeBase(KBConfig(near_miss_reading=900))
    assert not careful.learn(Experience(p, "TFW", outcome=close)).useful
    clear = Outcome(**step, sensors_after=(0, 0, 700, 690, 0, 0))  # type: ignore[arg-type]
    assert careful.learn(Experience(p, "TFW", outcome=clear)).useful


def test_a_reading_in_a_gap_of_the_partition_fires_no_rule_that_tests_it() -> None:
    """D0 = 250 has no distance term at all under ``GAPPED_DISTANCE``: the rule reached by
    "D0 is not VF" cannot fire (strength 0). Before the fix it was listed among the fired
    rules, so clients reported outcomes for it, and as an over-general rule it made the
    whole decision an explore."""
    kb = KnowledgeBase(KBConfig(membership={"distance": GAPPED_DISTANCE}))
    features = ("D0", "D1", "D2", "D3", "D4", "D5", "GRL")

    def vector(d0: str, grl: str) -> dict[str, str]:
        return dict(zip(features, (d0, "VF", "SC", "SC", "VF", "VF", grl), strict=True))

    kb.learn_vectors(
        1,
        [
            (vector("VF", "FR"), "TLE"),
            (vector("SF", "FR"), "TRI"),
            (vector("VF", "SL"), "TSL"),
            (vector("SF", "SL"), "TSL"),
        ],
    )
    percept = Percept((250, 0, 450, 450, 0, 0), 10.0)
    values = {**{f"D{i}": float(v) for i, v in enumerate(percept.sensors)}, "GRL": 10.0}
    names = [r.id for r in kb.rules(1)]
    expected = [names[i] for i in kb.fuzzy_engine(1).infer(values).fired]

    d = kb.decide(percept)

    assert [r.rule_id for r in d.fired_rules] == expected
    assert all(r.strength > 0.0 for r in d.fired_rules)


READINGS = st.sampled_from((0, 120, 300, 560, 700, 760, 900, 1023))


@settings(max_examples=40, deadline=None)
@given(
    mode=st.sampled_from(("fuzzy", "crisp")),
    policy=st.sampled_from(("all", "new")),
    steps=st.lists(
        st.tuples(
            st.tuples(*[READINGS] * 6),
            st.floats(-180, 180),
            st.booleans(),
            st.booleans(),
        ),
        min_size=1,
        max_size=25,
    ),
)
def test_learning_effect_says_what_learn_will_do(
    mode: str, policy: str, steps: list[tuple[tuple[int, ...], float, bool, bool]]
) -> None:
    """``learning_effect`` (the audit page's judged column) tells, before ``learn``, its
    usefulness and how many examples it adds, whatever was learned before."""
    kb = KnowledgeBase(KBConfig(mode=mode, learn_policy=policy))  # type: ignore[arg-type]
    for sensors, angle, useful, follow in steps:
        percept = Percept(sensors, angle)
        fired = kb.decide(percept).fired_rule_ids if follow else ()
        action = kb.space.classes[int(abs(angle)) % len(kb.space.classes)]
        e = Experience(percept, action, useful=useful, fired_rules=fired)
        said = kb.learning_effect(e)
        world = kb.world_of_experience(e)
        before = kb.summary(world, exact=False).examples
        result = kb.learn(e)
        assert said == (result.useful, kb.summary(world, exact=False).examples - before)


readings = st.integers(0, 1023)
coordinates = st.floats(-0.05, 0.05, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(
    st.lists(readings, min_size=6, max_size=6),
    st.sampled_from([None, "LE", "RI"]),
    st.tuples(coordinates, coordinates, st.floats(-180, 180, allow_nan=False)),
    st.one_of(st.none(), st.lists(readings, min_size=6, max_size=6)),
    st.booleans(),
)
def test_the_reason_for_not_useful_is_given_exactly_when_learn_finds_it_not_useful(
    sensors: list[int],
    wall_side: str | None,
    after: tuple[float, float, float],
    sensors_after: list[int] | None,
    collided: bool,
) -> None:
    """``not_useful_because`` (the audit page's reason) is None exactly when ``learn`` judges
    the outcome useful: eq 4.10, the near-miss rule and, in w4, the wall rule."""
    kb = KnowledgeBase(KBConfig(near_miss_reading=900))
    outcome = Outcome(
        Pose(0.0, 0.0, 30.0),
        Pose(*after),
        Point(0.3, 0.2),
        collided=collided,
        sensors_after=None if sensors_after is None else tuple(sensors_after),
    )
    percept = Percept(tuple(sensors), 10.0, wall_side=wall_side)  # type: ignore[arg-type]
    e = Experience(percept, "TFW", outcome=outcome)
    if wall_side is not None:  # §7.12, as docs/knowledge.md states it
        side = (0, 1) if wall_side == "LE" else (4, 5)
        expected = (
            not collided
            and moved_forward(outcome)
            and (
                sensors_after is None
                or (max(sensors_after) < 900 and max(sensors_after[i] for i in side) >= 200)
            )
        )
    else:  # eq 4.10 with its edge cases, and the near-miss rule
        near = sensors_after is not None and max(sensors_after) >= 900
        expected = not near and not collided and outcome.travelled > 1e-12 and cost(outcome) >= 0
    reason = kb.not_useful_because(e)
    assert (reason is None) == expected
    assert kb.learn(e).useful == expected


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(["fuzzy", "crisp"]),
    st.sampled_from(["all", "new"]),
    st.lists(
        st.tuples(
            st.lists(st.sampled_from([0, 0, 120, 400, 800, 1023]), min_size=6, max_size=6),
            st.floats(-180, 180, allow_nan=False),
            st.booleans(),  # useful
            st.booleans(),  # followed the decision (its fired rules)
            st.integers(0, 9),  # > 6: unlearn an earlier learned one instead
        ),
        min_size=1,
        max_size=40,
    ),
)
def test_a_world_rebuilt_in_one_batch_equals_its_events_one_by_one(
    mode: str, policy: str, steps: list[tuple[list[int], float, bool, bool, int]]
) -> None:
    """``rebuild_world`` (start-up verification, past versions) gives the same world, hash
    and version as ``learn`` and ``unlearn`` of its events in order."""
    kb = KnowledgeBase(KBConfig(mode=mode, learn_policy=policy))  # type: ignore[arg-type]
    history: dict[int, list[tuple[str, Experience]]] = {}
    learned: list[Experience] = []
    for sensors, angle, useful, follow, pick in steps:
        if pick > 6 and learned:
            e = learned.pop(pick % len(learned))
            kb.unlearn(e)
            history.setdefault(kb.world_of_experience(e), []).append(("unlearn", e))
            continue
        percept = Percept(tuple(sensors), angle)
        fired = kb.decide(percept).fired_rule_ids if follow else ()
        action = kb.space.classes[pick % len(kb.space.classes)]
        e = Experience(percept, action, useful=useful, fired_rules=fired)
        kb.learn(e)
        learned.append(e)
        history.setdefault(kb.world_of_experience(e), []).append(("learn", e))
    rebuilt = KnowledgeBase(kb.config)
    for world, events in history.items():
        rebuilt.rebuild_world(world, events)
        assert rebuilt.version(world) == kb.version(world) == len(events)
        assert rebuilt.world_to_json(world) == kb.world_to_json(world)
        assert rebuilt.content_hash(world) == kb.content_hash(world)


_READING = st.sampled_from([0, 0, 150, 400, 800, 950, 1023])


@settings(max_examples=25, deadline=None)
@given(
    st.sampled_from(
        [
            KBConfig(w4_failures="learn"),
            KBConfig(w4_failures="contact", w4_usefulness="band", near_miss_reading=900),
            KBConfig(mode="crisp", w4_failures="learn", learn_policy="new"),
        ]
    ),
    st.lists(
        st.tuples(
            st.tuples(*[_READING] * 6),
            st.sampled_from([None, "LE", "RI"]),
            st.tuples(*[_READING] * 6),  # the readings after the step
            st.floats(-0.02, 0.02),  # the step's displacement along x
            st.booleans(),  # collided
            st.integers(0, 9),  # > 6: unlearn an earlier learned one instead
        ),
        min_size=1,
        max_size=30,
    ),
)
def test_a_rebuilt_world_equals_its_events_with_outcomes_and_w4_failures(
    config: KBConfig, steps: list[tuple[Any, ...]]
) -> None:
    """``rebuild_world`` equals the events one by one when usefulness comes from outcomes: the
    w4 rules (step, band), failures learned as examples, near misses, decided rules followed."""
    kb = KnowledgeBase(config)
    history: dict[int, list[tuple[str, Experience]]] = {}
    learned: list[Experience] = []
    for sensors, side, after, dx, collided, pick in steps:
        if pick > 6 and learned:
            e = learned.pop(pick % len(learned))
            kb.unlearn(e)
            history.setdefault(kb.world_of_experience(e), []).append(("unlearn", e))
            continue
        percept = Percept(sensors, 45.0, wall_side=side)
        decision = kb.decide(percept)
        outcome = Outcome(Pose(0, 0, 0), Pose(dx, 0.001, 0), Point(1, 1), None, collided, after)
        action = kb.space.classes[pick % len(kb.space.classes)]
        e = Experience(percept, action, outcome=outcome, fired_rules=decision.fired_rule_ids)
        kb.learn(e)
        learned.append(e)
        history.setdefault(kb.world_of_experience(e), []).append(("learn", e))
    rebuilt = KnowledgeBase(config)
    for world, events in history.items():
        rebuilt.rebuild_world(world, events)
        assert rebuilt.world_to_json(world) == kb.world_to_json(world)
        assert rebuilt.rules_json(world, cv=False) == kb.rules_json(world, cv=False)
    for sensors, side, *_ in steps:
        probe = Percept(sensors, -60.0, wall_side=side)
        assert rebuilt.decide(probe) == kb.decide(probe)


def test_rebuilding_refuses_what_unlearn_refuses() -> None:
    e = Experience(Percept((0,) * 6, 30.0), "TSL", useful=True)
    other = Experience(Percept((0,) * 6, -90.0), "TRI", useful=True)
    kb = KnowledgeBase()
    with pytest.raises(ValueError, match="nothing was learned in w0"):
        kb.rebuild_world(0, [("unlearn", e)])
    with pytest.raises(ValueError, match="never learned in w0"):
        kb.rebuild_world(0, [("learn", e), ("unlearn", other)])
    with pytest.raises(ValueError, match="an experience of w0 in the history of w1"):
        kb.rebuild_world(1, [("learn", e)])
    assert kb.version(0) == 0  # nothing changed


def test_unlearn_in_a_world_at_version_0_is_refused_as_rebuilding_refuses_it() -> None:
    """Setting a world's prune states (the service does it for every world at start) creates
    it at version 0; there ``unlearn`` of an experience that leaves no trace was accepted as an
    event (version 1), while ``rebuild_world`` of the same history refuses it: the world built
    from its log would not be the one built event by event."""
    traceless = Experience(Percept((0,) * 6, 30.0), "TSL", useful=False)
    kb = KnowledgeBase()
    kb.set_prune_states(0, [])
    with pytest.raises(ValueError, match="nothing was learned in w0"):
        kb.unlearn(traceless)
    with pytest.raises(ValueError, match="nothing was learned in w0"):
        KnowledgeBase().rebuild_world(0, [("unlearn", traceless)])
    assert kb.version(0) == 0
    kb.learn(traceless)
    assert kb.unlearn(traceless).version == 2  # once something happened, as before
