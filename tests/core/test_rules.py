"""Rules for audit: text, JSON and FLL renderings (DESIGN §3.9)."""

from __future__ import annotations

import random
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from service.core.fuzzy.rules import Condition
from service.core.knowledge import Experience, KBConfig, KnowledgeBase
from service.core.percepts import Percept
from service.core.rules import (
    RENDERING_REVISIONS,
    RulesHeader,
    RuleView,
    condition_text,
    rule_id,
    rule_json,
    rule_line,
)

D = ("VF", "SF", "SC", "CL", "VC")
DOMAINS = {f"D{i}": D for i in range(6)}


def test_the_design_examples_render_exactly() -> None:
    r4 = RuleView(
        id="w3:x",
        world=3,
        number=4,
        conditions=(
            Condition.is_("D2", "SF"),
            Condition.is_("D1", "SF"),
            Condition.is_not("D3", "VF", D),
            Condition.is_("D4", "VF"),
        ),
        classes={"TSR": 5, "TFW": 8},
        cover=13,
    )
    assert rule_line(r4, DOMAINS) == (
        "R4: IF D2 is SF AND D1 is SF AND D3 is not VF AND D4 is VF "
        "THEN turn is TFW (0.62) or TSR (0.38)  [cover 13]"
    )
    r9 = RuleView(
        "w3:y",
        3,
        9,
        (Condition.is_("D1", "VC"),),
        {"TLB": 3},
        3,
        inhibited=True,
        useful=2,
        harmful=9,
    )
    assert (
        rule_line(r9, DOMAINS)
        == "R9 (inhibited: useful 2/11): IF D1 is VC THEN turn is TLB  [cover 3]"
    )
    header = RulesHeader(3, "default", 118, 72, 15, 96.7)
    assert (
        header.text()
        == "# w3 · knowledge base default · version 118 · 72 examples · 15-fold CV accuracy 96.7%"
    )


@pytest.mark.parametrize(
    ("allowed", "text"),
    [
        ({"SF"}, "D0 is SF"),
        ({"SF", "SC", "CL", "VC"}, "D0 is not VF"),
        ({"SC", "CL", "VC"}, "D0 is neither VF nor SF"),
        ({"SF", "SC"}, "D0 is SF or SC"),
    ],
)
def test_condition_text(allowed: set[str], text: str) -> None:
    assert condition_text(Condition("D0", frozenset(allowed)), D) == text


def test_rule_id_ignores_condition_order() -> None:
    a = (Condition.is_("D2", "SF"), Condition.is_not("D3", "VF", D))
    assert rule_id(2, a) == rule_id(2, tuple(reversed(a)))
    assert rule_id(2, a) != rule_id(3, a)
    assert re.fullmatch(r"w2:[0-9a-f]{8}", rule_id(2, a))


def trained(n: int = 120, seed: int = 0) -> KnowledgeBase:
    rng = random.Random(seed)
    kb = KnowledgeBase(KBConfig(cv_folds=5))
    for _ in range(n):
        sensors = tuple(rng.choice((0, 0, 150, 300, 600)) for _ in range(6))
        angle = rng.uniform(-179, 179)
        action = kb.space.class_of(angle if sensors[2] + sensors[3] < 300 else -angle)
        kb.learn(Experience(Percept(sensors, angle), action, useful=True))
    return kb


def test_text_is_stable_and_complete() -> None:
    kb = trained()
    for w in range(4):
        text = kb.rules_text(w)
        assert text == kb.rules_text(w)
        lines = text.splitlines()
        assert lines[0].startswith(f"# w{w} · knowledge base default · version {kb.version(w)}")
        assert len(lines) - 1 == len(kb.rules(w))
        for i, line in enumerate(lines[1:], start=1):
            assert line.startswith(f"R{i}: IF ")
            assert re.search(r"\[cover \d+\]$", line)
    assert KnowledgeBase.from_json(kb.to_json()).rules_text(2) == kb.rules_text(2)


def test_json_rendering() -> None:
    kb = trained()
    doc = kb.rules_json(2)
    assert doc["world"] == 2
    assert doc["version"] == kb.version(2)
    rule = doc["rules"][0]
    assert set(rule) == {
        "id", "number", "world", "text", "conditions", "classes", "frequencies",
        "cover", "inhibited", "over_general", "useful", "harmful",
    }  # fmt: skip
    assert rule["cover"] == sum(rule["classes"].values())
    assert abs(sum(rule["frequencies"].values()) - 1.0) < 1e-9
    assert sum(r["cover"] for r in doc["rules"]) == doc["examples"]


FUZZYLITE = shutil.which("fuzzylite")


@pytest.mark.skipif(
    FUZZYLITE is None, reason="the fuzzylite CLI is not installed (apt-get install fuzzylite)"
)
def test_fll_in_real_fuzzylite_gives_the_same_turn(tmp_path: Path) -> None:
    kb = trained(200, seed=1)
    world = 2
    fll = tmp_path / "w2.fll"
    fll.write_text(kb.rules_fll(world))
    rng = random.Random(7)
    cases = []
    while len(cases) < 60:
        p = Percept(tuple(rng.randrange(0, 700) for _ in range(6)), rng.uniform(-179, 179))
        d = kb.decide(p)
        if d.knowledge_world != world or d.turn is None:
            continue
        # fuzzylite has no seam policy: skip the few cases where TLB and TRB both fire and the
        # engine's dominant-side policy (DESIGN §3.7 / docs/fuzzy.md) changes the answer.
        if d.activation.get("TLB", 0) > 0 and d.activation.get("TRB", 0) > 0:
            continue
        cases.append((p, d.turn))
    data = tmp_path / "in.fld"
    data.write_text(
        "".join(" ".join(f"{v:.9f}" for v in (*p.sensors, p.goal_angle)) + "\n" for p, _ in cases)
    )
    out = tmp_path / "out.fld"
    subprocess.run(
        [
            FUZZYLITE,
            "-i",
            str(fll),
            "-of",
            "fld",
            "-d",
            str(data),
            "-o",
            str(out),
            "-dheader",
            "false",
            "-decimals",
            "6",
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    results = [float(line.split()[-1]) for line in out.read_text().splitlines() if line.strip()]
    assert len(results) == len(cases)
    for (_, turn), fl in zip(cases, results, strict=True):
        assert abs(turn - fl) <= 0.05


def test_inhibited_rules_are_disabled_in_the_engine() -> None:
    kb = KnowledgeBase(KBConfig(inhibition_min_evidence=1, inhibition_ratio=0.5))
    p = Percept((0,) * 6, 30.0)
    kb.learn(Experience(p, "TSL", useful=True))
    rid = kb.decide(p).fired_rule_ids
    kb.learn(Experience(p, "TSL", useful=False, fired_rules=rid))
    engine = kb.fuzzy_engine(0)
    assert [r.enabled for r in engine.rules] == [False]
    assert engine.infer({"GRL": 30.0}).output is None


@pytest.mark.parametrize(
    ("examples", "said"), [(0, "0 examples"), (1, "1 example"), (2, "2 examples")]
)
def test_the_header_counts_examples_in_the_singular_for_one(examples: int, said: str) -> None:
    """The header said ``1 examples``."""
    text = RulesHeader(1, "default", examples, examples, 15, None).text()
    assert f" · {said} · " in text


@pytest.mark.parametrize(
    ("classes", "said"),
    [
        ({"TFW": 399, "TSR": 1}, "turn is TFW (>0.99) or TSR (<0.01)"),  # said (1.00), (0.00)
        ({"TFW": 199, "TSR": 1}, "turn is TFW (0.99) or TSR (0.01)"),  # 0.995 and 0.005
        ({"TFW": 5, "TSR": 3}, "turn is TFW (0.62) or TSR (0.38)"),
        ({"TLE": 1, "TRI": 1, "TSL": 1}, "turn is TLE (0.33) or TRI (0.33) or TSL (0.33)"),
    ],
)
def test_a_rule_never_rounds_a_class_to_a_frequency_of_0_or_1(
    classes: dict[str, int], said: str
) -> None:
    rule = RuleView("w3:x", 3, 1, (Condition.is_("D2", "SF"),), classes, sum(classes.values()))
    assert rule_line(rule, DOMAINS) == (
        f"R1: IF D2 is SF THEN {said}  [cover {sum(classes.values())}]"
    )


@pytest.mark.parametrize(
    ("accuracy", "said"),
    [(2499 / 2500 * 100, ">99.9%"), (100.0, "100.0%"), (0.01, "<0.1%"), (0.0, "0.0%")],
)
def test_the_header_never_rounds_a_cv_accuracy_to_100_or_0_percent(
    accuracy: float, said: str
) -> None:
    """2,499 of 2,500 said ``CV accuracy 100.0%``."""
    text = RulesHeader(1, "default", 3, 2500, 15, accuracy).text()
    assert text.endswith(f"15-fold CV accuracy {said}")


def test_json_embeds_the_rule_text_so_its_revision_moved_with_the_frequencies() -> None:
    """JSON's per-rule ``text`` is the text rendering's rule body: when 7327b04 stopped a
    frequency of 399 in 400 reading ``(1.00)`` (text revision 2), the JSON body changed with it,
    so its revision (in the rules' ETag) must have moved too, or a cache revalidated the old
    body with a 304."""
    rule = RuleView("w3:x", 3, 1, (Condition.is_("D2", "SF"),), {"TFW": 399, "TSR": 1}, 400)
    assert rule_json(rule, DOMAINS)["text"] == "IF D2 is SF THEN turn is TFW (>0.99) or TSR (<0.01)"
    assert rule_line(rule, DOMAINS).startswith(f"R1: {rule_json(rule, DOMAINS)['text']}")
    assert RENDERING_REVISIONS["json"] >= 2  # 1 rendered (1.00) and (0.00)
