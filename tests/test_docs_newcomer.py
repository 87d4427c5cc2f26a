"""What a newcomer meets first in README.md and docs/ is true and complete: the rule vocabulary
(README's "Reading the rules", docs/knowledge.md's glossary) as the code defines it, the quick
start's commands, the Python example's comment after the curls before it, the idempotency
sentence and docs/api.md's answer shapes, each checked against the code or the running app."""

from __future__ import annotations

import re
from pathlib import Path

import httpx

from service.core.fuzzy.defaults import (
    DISTANCE_CORNERS,
    DISTANCE_TERMS,
    GRL_TERMS,
    TURN_CENTRES,
    TURN_TERMS,
    angle_corners,
    distance_variable,
    goal_variable,
    turn_variable,
)
from service.core.fuzzy.defuzzifiers import Centroid
from service.core.knowledge.actions import CRISP_ANGLES, CRISP_CLASSES
from service.core.knowledge.base import KnowledgeBase
from service.core.knowledge.config import KBConfig
from service.core.knowledge.defuzzify import TurnDefuzzifier
from service.core.knowledge.types import Experience
from service.core.percepts import (
    CRISP_THRESHOLD,
    SECTORS_7,
    UNCERTAIN_BAND,
    Percept,
    crisp_symbol,
    world_of,
)
from tests.test_readme import served  # noqa: F401  (the README's live service, a fixture)

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
KNOWLEDGE = (ROOT / "docs" / "knowledge.md").read_text(encoding="utf-8")
PERCEPT = {"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0, "robot_id": "r1"}


def _section(text: str, heading: str) -> str:
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def _deg(value: float) -> str:
    """A number as the docs write it: ``g`` format with a real minus sign."""
    return f"{value:g}".replace("-", "−")


def _label_starts(variable: object, values: list[float]) -> dict[str, float]:
    """The first of ``values`` at which each term is the variable's label (strongest term)."""
    starts: dict[str, float] = {}
    for x in values:
        starts.setdefault(variable.label(x), x)  # type: ignore[attr-defined]
    return starts


def test_knowledge_md_defines_every_term_a_rule_can_name() -> None:
    """The rule vocabulary was defined nowhere: a rule read ``IF GRL is LB AND D5 is SF …
    THEN turn is TLB (0.33) or TLE (0.33)`` and no page expanded a term or said what GRL is."""
    section = _section(KNOWLEDGE, "Reading the rules")
    glossary = " ".join(section.split())
    for term, corners in DISTANCE_CORNERS.items():
        assert f"{term} ({', '.join(_deg(c) for c in corners)})" in glossary, term
    left = angle_corners(GRL_TERMS)
    for term in ("LB", "LE", "SL", "FR"):
        assert f"{term} ({', '.join(_deg(c) for c in left[term])})" in glossary, term
    # where each distance term is the label: VF 0–132, SF 133–283, …
    starts = _label_starts(distance_variable("D0"), [float(x) for x in range(1024)])
    ends = [*(int(starts[t]) - 1 for t in DISTANCE_TERMS[1:]), 1023]
    firsts = [int(starts[t]) for t in DISTANCE_TERMS]
    for term, start, end in zip(DISTANCE_TERMS, firsts, ends, strict=True):
        assert re.search(rf"`{term}` [a-z ]+ \({start}–{end}[:)]", glossary), term
    grl = _label_starts(goal_variable(), [x / 10 for x in range(0, 1801)])
    for term, upper in (("SL", "LE"), ("LE", "LB")):
        assert f"`{term}` " in glossary
        assert f"({_deg(grl[term])}° to {_deg(grl[upper])}°" in glossary, term
    assert f"`FR` front ({_deg(-grl['SL'])}° to {_deg(grl['SL'])}°)" in glossary
    assert f"`LB` left big ({_deg(grl['LB'])}° to 180°" in glossary
    # the turn terms: their centres and the turn of each alone
    alone = TurnDefuzzifier(turn_variable(), Centroid())
    for i, term in enumerate(TURN_TERMS):
        activation = [0.0] * len(TURN_TERMS)
        activation[i] = 1.0
        row = re.search(rf"^\| `{term}` \| [^|]+ \| ([^|]+) \| ([^|]+) \|$", section, re.M)
        assert row, term
        assert row[1].startswith(f"{_deg(TURN_CENTRES[term])}°"), (term, row[1])
        assert row[2].strip() == f"{_deg(round(alone.crisp(activation)))}°", (term, row[2])
    for name in (*CRISP_CLASSES, *SECTORS_7, "WallLoc", "GRL", "D0", "S0"):
        assert f"`{name}`" in glossary, name
    for name, angle in CRISP_ANGLES.items():
        assert f"`{name}` {'+' if angle > 0 else ''}{_deg(angle)}°" in glossary, name


def test_the_readme_says_how_to_read_a_rule() -> None:
    """README's table names every term with its meaning, the turns with their centres, and
    points to the glossary; the pages that sent readers to docs/knowledge.md for the centre
    angles, where there were none, point to the glossary too."""
    table = " ".join(_section(README, "Reading the rules").split())
    assert "docs/knowledge.md#reading-the-rules" in table
    for term in (*DISTANCE_TERMS, *GRL_TERMS, *CRISP_CLASSES, *SECTORS_7):
        assert f"`{term}`" in table, term
    for term in TURN_TERMS:
        assert re.search(rf"`{term}` [a-z ]+\({_deg(TURN_CENTRES[term])}°\)", table), term
    for page in ("api.md", "client.md"):
        text = (ROOT / "docs" / page).read_text(encoding="utf-8")
        assert "knowledge.md#reading-the-rules" in text, page
        assert "centre angle (docs/knowledge.md)" not in text, page


def test_the_docs_give_crisp_mode_its_own_rule_for_the_world() -> None:
    """README said the example percept is w1 because "a sensor sees an obstacle when its
    reading is not VF", and the glossary's crisp ``Y`` was 750 or more; but a crisp knowledge
    base counts a sensor towards the world only above 750 + 153, so that percept is w0 there."""
    counts_above = CRISP_THRESHOLD + UNCERTAIN_BAND
    assert (CRISP_THRESHOLD, UNCERTAIN_BAND, counts_above) == (750, 153, 903)
    assert (crisp_symbol(CRISP_THRESHOLD - 1), crisp_symbol(CRISP_THRESHOLD)) == ("N", "Y")
    one = [0] * 6
    one[2] = counts_above
    assert world_of(one, mode="crisp") == 0
    one[2] = counts_above + 1
    assert world_of(one, mode="crisp") == 1
    crisp = KnowledgeBase(KBConfig(mode="crisp"))
    fuzzy = KnowledgeBase(KBConfig())
    example = Percept(sensors=tuple(PERCEPT["sensors"]), goal_angle=30.0)  # type: ignore[arg-type]
    seen = Percept(sensors=(0, 0, 950, 0, 0, 0), goal_angle=30.0)
    assert (fuzzy.world_of_percept(example), crisp.world_of_percept(example)) == (1, 0)
    assert crisp.world_of_percept(seen) == 1
    assert (KBConfig().crisp_threshold, KBConfig().uncertain_band) == (750, 153)

    readme = " ".join(README.split())
    assert (
        "The example's percept is world 1 in fuzzy mode (the `default` knowledge base's)" in readme
    )
    assert (
        f"In crisp mode a sensor counts towards the world only above {counts_above} "
        f"({CRISP_THRESHOLD} plus the uncertain band of {UNCERTAIN_BAND}, §4.8.3): there the same "
        "percept is world 0, and `[0, 0, 950, 0, 0, 0]` world 1."
    ) in readme
    assert (
        f"`Y` ({CRISP_THRESHOLD} or more) or `N` (a sensor counts towards the world only above "
        f"{counts_above}: {CRISP_THRESHOLD} + {UNCERTAIN_BAND})"
    ) in readme
    glossary = " ".join(_section(KNOWLEDGE, "Reading the rules").split())
    assert f"`Y` (the reading is {CRISP_THRESHOLD} or more)" in glossary
    assert f"a reading within {UNCERTAIN_BAND} of {CRISP_THRESHOLD} is taken both ways" in glossary
    assert (
        f"counts towards the percept's world only above {counts_above} "
        f"({CRISP_THRESHOLD} + {UNCERTAIN_BAND}: an uncertain sensor does not count"
    ) in glossary
    assert "`[0, 12, 800, 640, 3, 0]` is world 0, `[0, 0, 950, 0, 0, 0]` world 1" in glossary
    assert f"{CRISP_THRESHOLD} to {counts_above} that did not count" in glossary


def test_the_quick_start_waits_for_the_service_and_shows_curl_errors() -> None:
    """``make serve &`` then a curl at once failed silently on a first run: the install takes
    a minute and ``curl -s`` prints nothing when the connection is refused. The wait loop
    spun forever when ``make serve`` failed: it stops when the background job has ended."""
    block = README.split("## Calling the API\n", 1)[1].split("```console\n", 1)[1]
    lines = [line for line in block.split("```", 1)[0].splitlines() if line.startswith("$ ")]
    assert lines[0].startswith("$ make serve &")
    assert lines[1].split("#")[0].strip() == (
        "$ until curl -sf localhost:8000/health >/dev/null; "
        "do kill -0 $! 2>/dev/null || break; sleep 1; done"
    )
    curls = [line for line in lines[2:] if line.startswith("$ curl ")]
    assert curls
    assert all(line.startswith("$ curl -sS ") for line in curls), curls


def test_the_python_example_says_what_it_gets_after_the_curls(served: str) -> None:  # noqa: F811
    """The README's curls teach w1 the percept (TSL); its Python example then said
    ``# decision.explore: nothing learned yet``, which it no longer was. A retry of the /learn
    with its key is replayed, and another body under that key is a 409, as the README says."""
    httpx.post(f"{served}/decide", json=PERCEPT).raise_for_status()
    experience = {"percept": PERCEPT, "action": "TSL", "useful": True}
    first = httpx.post(f"{served}/learn", headers={"Idempotency-Key": "r1-1"}, json=experience)
    again = httpx.post(f"{served}/learn", headers={"Idempotency-Key": "r1-1"}, json=experience)
    assert (again.content, again.headers["Idempotent-Replayed"]) == (first.content, "true")
    other = httpx.post(
        f"{served}/learn", headers={"Idempotency-Key": "r1-1"}, json={**experience, "action": "TLE"}
    )
    assert other.status_code == 409
    flat = " ".join(README.split())
    assert "the same key with the same body again is a retry" in flat
    assert "(header `Idempotent-Replayed: true`)" in flat
    assert "another body under a key already used is a `409`" in flat

    block = README.split("```python", 1)[1].split("```", 1)[0]
    lines = block.splitlines()
    comment = lines[lines.index("    decision = fdt.decide(percept)") - 1]
    namespace: dict[str, object] = {}
    exec(compile(block.replace("http://127.0.0.1:8000", served), "README.md", "exec"), namespace)
    decision = namespace["decision"]
    assert not decision.explore  # type: ignore[attr-defined]
    turn, term = decision.turn, decision.term  # type: ignore[attr-defined]
    assert f"after the curls above, w1's R1: turn {turn} ({term})" in comment


def test_the_api_table_gives_the_answer_shapes_the_app_returns(tmp_path: Path) -> None:
    """docs/api.md's table said ``GET /kbs`` answers a list; it answers ``{"kbs": [...]}``.
    Its page also says ``accepted`` is true in every answered /learn."""
    from fastapi.testclient import TestClient

    from service.app import create_app
    from service.settings import Settings

    api = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    rows = {
        m[1]: m[2]
        for m in re.finditer(r"^\| `(GET /\w+)[^|]*\| [^|]+ \| ([^\n]+) \|$", api, flags=re.M)
    }
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'shapes.sqlite3'}"))
    with TestClient(app) as client:
        kbs = client.get("/kbs").json()
        worlds = client.get("/worlds").json()
        health = client.get("/health").json()
        learned = client.post(
            "/learn", json={"percept": PERCEPT, "action": "TSL", "useful": False}
        ).json()
    assert set(kbs) == {"kbs"}
    assert isinstance(kbs["kbs"], list)
    assert rows["GET /kbs"].startswith('`{"kbs": [{"name", "mode", "config", …}…]}`')
    assert set(worlds) == {"kb", "mode", "worlds"}
    assert rows["GET /worlds"].startswith('`{"kb", "mode", "worlds": [WorldSummary…]}`')
    assert health == {"status": "ok"}
    assert rows["GET /health"].startswith('`{"status": "ok"}`')
    assert (learned["accepted"], learned["learned"]) == (True, False)
    assert "`accepted` is `true` in every `200`" in " ".join(api.split())


def test_api_md_says_a_w4_failure_grows_the_tree_with_w4_failures_learn() -> None:
    """docs/api.md's ``learned`` said only a useful experience grows the tree; with
    ``w4_failures="learn"`` a w4 step judged not useful grows it too, under its failure label."""
    api = " ".join((ROOT / "docs" / "api.md").read_text(encoding="utf-8").split())
    assert (
        'with `w4_failures="learn"` a w4 step judged not useful does too, under its failure '
        "label `failed:<class>`"
    ) in api
    wall = Percept(sensors=(0, 0, 0, 0, 500, 0), goal_angle=30.0, wall_side="RI")
    failed = Experience(percept=wall, action="TSL", useful=False)
    for policy, grows in (("ignore", False), ("learn", True)):
        result = KnowledgeBase(KBConfig(w4_failures=policy)).learn(failed)
        assert (result.world, result.useful, result.learned) == (4, False, grows), policy
