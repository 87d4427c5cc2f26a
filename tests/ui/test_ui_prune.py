"""The prune state on the audit pages (§7.9): what is in effect, the recorded decision that is
not yet, and where the history and the diffs switch between the full and the pruned tree.

The world page used to infer "not kept" from the state in use alone: a decision to prune,
recorded and taking effect at the next learning event, read "not pruned (…, not kept)" and the
overview "pruned: no"; the next /learn then pruned the tree and its rules dropped from 7 to 1
with nothing in the history or the diff saying why.
"""

from __future__ import annotations

import random
import re
import threading
from typing import Any

import pytest

from service.core.knowledge import KnowledgeBase
from service.core.knowledge.world import PruneJob

ACCEPTS = {"prune_threshold": 50, "cv_folds": 5, "required_accuracy": 0.0}
REJECTS = {"prune_threshold": 50, "cv_folds": 5, "required_accuracy": 99.0}
USELESS = {"percept": {"sensors": [0] * 6, "goal_angle": 0.0}, "action": "TFW", "useful": False}


def text_of(html: str) -> str:
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html))


def noisy(n: int, seed: int = 0) -> list[dict[str, Any]]:
    """w0 experiences so noisy that MDL prunes the tree to one leaf."""
    space = KnowledgeBase().space
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        angle = rng.choice((-150.0, -75.0, -30.0, 0.0, 30.0, 75.0, 150.0))
        action = space.class_of(angle) if rng.random() < 0.25 else rng.choice(space.classes)
        out.append(
            {"percept": {"sensors": [0] * 6, "goal_angle": angle}, "action": action, "useful": True}
        )
    return out


def learn(client: Any, body: Any) -> None:
    r = client.post("/learn", params={"kb": "k"}, json=body)
    assert r.status_code == 200, r.text
    assert client.app.state.fdt.registry.get("k").wait_for_pruning()


def prune_text(client: Any, **params: Any) -> str:
    html = client.get("/ui/worlds/w0", params={"kb": "k", **params}).text
    found = re.search(r'<p class="prune-state" id="prune-state">(.*?)</p>', html, re.S)
    assert found, html[:2000]
    return text_of(found[1]).strip()


def overview_cell(client: Any) -> str:
    html = client.get("/ui", params={"kb": "k"}).text
    found = re.search(r'data-world="w0">.*?<td class="pruned">(.*?)</td>', html, re.S)
    assert found
    return text_of(found[1]).strip()


@pytest.fixture
def accepting(make_ui_client: Any) -> Any:
    """A knowledge base whose policy keeps the pruned tree, with 80 noisy w0 examples: a
    decision to prune is recorded for version 81 (the next learning event)."""
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    learn(client, noisy(80))
    return client


def test_a_recorded_decision_not_in_effect_yet_is_shown_as_decided(accepting: Any) -> None:
    client = accepting
    text = prune_text(client)
    assert "not kept" not in text
    assert text.startswith("Prune state (§7.9) now: used unpruned")
    assert (
        "Decided: pruned, by a CV of 80 examples at version 80; takes effect at the next "
        "learning event (version 81), and the rules change with it."
    ) in text
    assert overview_cell(client) == "no · decided: pruned from version 81"
    facts = text_of(client.get("/ui/worlds/w0", params={"kb": "k"}).text)
    assert "not pruned (decided: pruned from the next learning event)" in facts

    learn(client, USELESS)  # version 81: the decision takes effect
    text = prune_text(client)
    assert "now: used pruned since version 81: decision pruned, by a CV of 80 examples" in text
    assert "Decided" not in text
    assert overview_cell(client) == "yes"
    # the past version says what came next
    past = prune_text(client, version=80)
    assert "at version 80: used unpruned" in past
    assert (
        "The next recorded decision, pruned, by a CV of 80 examples at version 80, took "
        "effect at version 81"
    ) in past


def test_after_a_rollback_the_restored_state_and_the_new_decision_are_shown(
    accepting: Any,
) -> None:
    client = accepting
    learn(client, USELESS)  # pruned from version 81
    r = client.post("/worlds/w0/rollback", params={"kb": "k"}, json={"to_version": 80})
    assert r.status_code == 200, r.text
    assert client.app.state.fdt.registry.get("k").wait_for_pruning()
    text = prune_text(client)
    assert "not kept" not in text
    assert "used unpruned: no prune decision in effect since version 82, where a rollback" in text
    assert (
        "Decided: pruned, by a CV of 80 examples at version 82; takes effect at the next "
        "learning event (version 83)"
    ) in text
    assert overview_cell(client) == "no · decided: pruned from version 83"


def test_no_decision_yet_while_its_cv_runs(make_ui_client: Any, monkeypatch: Any) -> None:
    """Above the threshold with the decision's CV still running: "no decision recorded yet",
    not "not kept"."""
    release = threading.Event()
    real = PruneJob.cv_job

    def held(job: PruneJob) -> Any:
        assert release.wait(30)
        return real(job)

    monkeypatch.setattr(PruneJob, "cv_job", held)
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "k", "config": ACCEPTS}).status_code == 201
    r = client.post("/learn", params={"kb": "k"}, json=noisy(80))
    assert r.status_code == 200, r.text
    try:
        text = prune_text(client)
        assert "not kept" not in text
        assert "A new decision is due (no decision recorded yet)" in text
        assert overview_cell(client) == "no · decision due"
    finally:
        release.set()
    assert client.app.state.fdt.registry.get("k").wait_for_pruning()
    assert "Decided: pruned" in prune_text(client)


def test_not_kept_only_when_the_decision_says_unpruned(make_ui_client: Any) -> None:
    client = make_ui_client()
    assert client.post("/kbs", json={"name": "k", "config": REJECTS}).status_code == 201
    learn(client, noisy(80))
    text = prune_text(client)
    assert "Decided: unpruned (the pruned tree was not kept), by a CV of 80 examples" in text
    assert re.search(r"The pruned tree's 5-fold CV accuracy on these 80 examples: [\d.]+%", text)
    assert "rules change" not in text  # unpruned now, unpruned then


def test_the_history_and_the_diff_say_where_the_tree_switches(accepting: Any) -> None:
    client = accepting
    learn(client, USELESS)  # version 81: pruned, 7 rules → 1
    html = client.get("/ui/worlds/w0", params={"kb": "k"}).text
    row = re.search(r'<tr class="shown prune-switch">(.*?)</tr>', html, re.S)
    assert row, "the history row of version 81 is not marked"
    assert ">81</a>" in row[1]
    assert (
        "prune state changes: the tree is used pruned from this version on (was unpruned); "
        "decision: pruned, by a CV of 80 examples at version 80"
    ) in text_of(row[1])
    assert html.count("prune-switch") == 1  # the other 80 rows changed no prune state

    diff = client.get("/ui/worlds/w0/diff", params={"kb": "k"}).text  # 80 → 81
    summary = text_of(re.search(r'id="diff-summary">(.*?)</p>', diff, re.S)[1])
    assert summary.startswith("1 appeared · 7 disappeared")
    note = re.search(r'id="diff-prune" role="status">(.*?)</p>', diff, re.S)
    assert note, "the diff does not say the tree was pruned"
    assert "The tree is used unpruned at version 80 and pruned at version 81 (§7.9)" in text_of(
        note[1]
    )
    assert "At version 81 : decision pruned, by a CV of 80 examples at version 80" in text_of(
        note[1]
    )
    # a diff within one state says nothing of pruning
    same = client.get("/ui/worlds/w0/diff", params={"kb": "k", "from": 10, "to": 20}).text
    assert 'id="diff-prune"' not in same


def test_a_past_version_names_a_decision_not_in_effect_yet_without_a_dead_link(
    accepting: Any,
) -> None:
    """The world stopped learning at version 80 with a decision for 81: a past version's page
    said it "took effect at version 81" and linked to a version that does not exist (404)."""
    client = accepting
    html = client.get("/ui/worlds/w0", params={"kb": "k", "version": 40}).text
    past = prune_text(client, version=40)
    assert (
        "The next recorded decision, pruned, by a CV of 80 examples at version 80, takes effect "
        "at the world's next learning event (version 81)."
    ) in past
    assert "took effect" not in past
    assert "version=81" not in html
    assert client.get("/ui/worlds/w0", params={"kb": "k", "version": 81}).status_code == 404


def test_the_diff_links_the_decisions_cv_figures_to_a_page_that_shows_them(
    accepting: Any,
) -> None:
    client = accepting
    learn(client, USELESS)  # version 81: pruned, decided on version 80
    diff = client.get("/ui/worlds/w0/diff", params={"kb": "k"}).text
    found = re.search(r'CV figures of those examples: <a href="([^"]+)"', diff)
    assert found, diff[:2000]
    target = found[1].replace("&amp;", "&")
    assert "version=80" in target
    assert "cv=1" in target
    shown = prune_text(client, version=80, cv=1)
    assert re.search(r"The pruned tree's 5-fold CV accuracy on these 80 examples: [\d.]+%", shown)


def test_a_rollback_of_a_world_that_never_had_a_decision_notes_no_prune_change(
    make_ui_client: Any,
) -> None:
    """A rollback records the prune state of the version it restores, "no decision" for a
    world that never had one: its history row read "prune decision takes effect: no decision
    (…); the tree stays unpruned", and its diff listed it, though nothing changed."""
    client = make_ui_client()
    assert client.post("/learn", json=noisy(12)).status_code == 200  # below any threshold
    assert client.post("/worlds/w0/rollback", json={"to_version": 6}).status_code == 200
    states = client.app.state.fdt.registry.get("default").kb.prune_states(0)
    assert [s.pruned for s in states] == [None]  # what the rollback recorded
    html = client.get("/ui/worlds/w0").text
    assert "rollback</strong> to version" in html
    assert "prune-change" not in html
    assert "prune decision" not in text_of(html)
    diff = client.get("/ui/worlds/w0/diff", params={"from": 6, "to": 18}).text
    assert 'id="diff-prune"' not in diff
