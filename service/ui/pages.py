"""What each audit page shows, read through the same registry and helpers as the API.

Every function here takes the app's state and checked parameters and returns the template's
context. Knowledge is read from the live knowledge base under its lock, or from a past version
through ``service.api.views.read_world`` (the path ``GET /rules?version=N`` uses); unknown
knowledge bases and versions raise the API's own 404 errors, unknown worlds and decisions
``NoPageError`` (a 404 page linking to what there is).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from fastapi import HTTPException
from markupsafe import Markup

from service.api.deps import MAX_VERSION, AppState
from service.api.errors import store_unreachable
from service.api.schemas import DECISION_ID_PATTERN, KB_NAME_PATTERN, WORLD_PATTERN
from service.api.views import read_world
from service.core.iti import CVReport
from service.core.knowledge import WORLDS, Experience, KnowledgeBase, WorldSummary
from service.core.percepts import crisp_symbol
from service.core.rules import RulesHeader
from service.core.rules_diff import RuleState, diff_rules
from service.runtime.errors import EventRefusedError, WorldRefusedError
from service.runtime.kb_state import KBRuntime
from service.runtime.registry import RefusedWorld
from service.store.codec import percept_from_dict
from service.ui import queries
from service.ui.legend import legend
from service.ui.output_set import aggregate, crisp_choice_svg, output_set_svg
from service.ui.prune_view import PruneView, between, changes_by_version, prune_view
from service.ui.svg import tree_svg

HISTORY_PAGE = 50
OTHER_KBS = "knowledge bases not loaded by this process (the switch lists those loaded)"
RECENT_DECISIONS = 25


class BadInputError(ValueError):
    """A page parameter that breaks its rule; the message names the field and the rule."""


class NoPageError(LookupError):
    """An address under ``/ui`` that names no page: a world other than w0..w4, or a path's
    ``decision_id`` that is none (the API answers ``/rules/w5`` 422 at ``["path", "world"]``;
    a person following or editing an address expects "not found"). A 404 page whose links
    lead to what there is (``offer``: ``"worlds"`` lists the worlds, ``"decisions"`` the
    page of recent decisions)."""

    def __init__(self, message: str, offer: str) -> None:
        super().__init__(message)
        self.offer = offer


def repeated_name(names: list[str]) -> str | None:
    """The first query parameter given a second time (``names`` as sent, repeats included),
    which a page refuses (:func:`given_twice`): it was read as its last value, so
    ``/ui/worlds/w1?version=3&version=9`` showed version 9 without a word (the API refuses it
    too, ``service.api.routing.check_query``).

    >>> repeated_name(["kb", "version"]) is None
    True
    >>> repeated_name(["kb", "version", "kb"])
    'kb'
    """
    seen: set[str] = set()
    for name in names:
        if name in seen:
            return name
        seen.add(name)
    return None


def given_twice(name: str) -> str:
    """What a page says of the query parameter ``name`` given more than once (422)."""
    return f"{name}: given more than once in the address; give it once"


def check_kb(kb: str) -> str:
    if not re.fullmatch(KB_NAME_PATTERN, kb):
        raise BadInputError(
            f"kb: {kb!r} must match {KB_NAME_PATTERN} (lower-case letters, digits, _ -)"
        )
    return kb


def check_world(world: str) -> int:
    """The number of a world in a page's address (``w0`` .. ``w4``); any other is no page
    (``NoPageError``)."""
    if not re.fullmatch(WORLD_PATTERN, world):
        raise NoPageError(f"no world {world!r}", "worlds")  # the page lists them
    return int(world[1:])


def check_version(field: str, text: str | None) -> int | None:
    """An optional version number (empty means none)."""
    if text is None or not text.strip():
        return None
    value = text.strip()
    # ASCII digits only: str.isdigit() also passes "²" and "٣", which int() refuses or reads
    if not re.fullmatch(r"[0-9]{1,20}", value) or int(value) > MAX_VERSION:
        raise BadInputError(f"{field}: {text!r} must be a whole number from 0 to {MAX_VERSION}")
    return int(value)


def check_flag(field: str, text: str | None) -> bool:
    """An optional ``1`` (empty or absent: no)."""
    if text is None or not text.strip():
        return False
    if text.strip() != "1":
        raise BadInputError(f"{field}: {text!r} must be 1 or left out")
    return True


def check_decision_id(decision_id: str, in_path: bool = False) -> str:
    """A ``decision_id`` as pasted in the form (a 422 naming the rule when it breaks it) or
    as a page's address holds it (``in_path``: a malformed one is no page, 404)."""
    value = decision_id.strip().lower()
    if not re.fullmatch(DECISION_ID_PATTERN, value):
        rule = "must be the 32 hexadecimal digits that POST /decide answered"
        if in_path:
            raise NoPageError(f"no decision {decision_id!r}: a decision_id {rule}", "decisions")
        raise BadInputError(f"decision_id: {decision_id!r} {rule}")
    return value


T = TypeVar("T")


def from_store(read: Callable[[], T], what: str, unavailable: list[str]) -> T | None:
    """``read()``, or None when the store cannot be reached (``what`` is then added to
    ``unavailable``, which the page shows): a page shows what the service holds in memory
    and marks only the parts read from the store, as the API serves from memory meanwhile."""
    try:
        return read()
    except Exception as exc:
        if not store_unreachable(exc):
            raise
        unavailable.append(what)
        return None


def kb_choices(state: AppState, unavailable: list[str] | None = None) -> list[dict[str, str]]:
    """Every knowledge base (the store's list); while the store cannot be reached, those this
    process has loaded."""
    noted = unavailable if unavailable is not None else []
    records = from_store(state.registry.records, OTHER_KBS, noted)
    if records is not None:
        return [{"name": r.name, "mode": r.mode} for r in records]
    loaded = ((n, state.registry.peek(n)) for n in state.registry.names())
    return [{"name": n, "mode": rt.mode} for n, rt in loaded if rt is not None]


def _kb_page(state: AppState, kb: str) -> tuple[KBRuntime, dict[str, Any]]:
    """The runtime of ``kb`` (404 when unknown) and what every page shows of it;
    ``unavailable`` lists what the page could not read from the store, ``refused`` the worlds
    this process does not follow (world → ``RefusedWorld``, as ``GET /ready`` lists them)."""
    rt = state.registry.get(kb)
    unavailable: list[str] = []
    choices = kb_choices(state, unavailable)
    return rt, {
        "kb": kb,
        "mode": rt.mode,
        "kbs": choices,
        "unavailable": unavailable,
        "refused": refused_worlds(state, kb),
    }


def refused_worlds(state: AppState, kb: str) -> dict[int, RefusedWorld]:
    """The worlds of ``kb`` this process does not follow (an event of their log it cannot
    apply: a newer release's), by world. Their pages show the version they stay at, which the
    log has moved past; without this the pages showed it as the world's current version, and
    the overview's "last learned" was the refused event's time (no store read, no lock:
    ``Registry.refused_worlds``)."""
    return {r.world: r for r in state.registry.refused_worlds() if r.kb == kb}


def _rule_texts(rules_json: dict[str, Any]) -> dict[str, str]:
    """Rule id → IF-THEN text, for the tree drawing's hover titles."""
    return {str(r["id"]): str(r["text"]) for r in rules_json.get("rules", [])}


def _prune_view(rt: KBRuntime, k: KnowledgeBase, summary: WorldSummary, current: bool) -> PruneView:
    """The prune state of ``summary``'s world and version; the recorded states and whether a
    decision is due come from the live knowledge base ``k`` (under its lock)."""
    world = summary.world
    return prune_view(
        k.prune_states(world),
        summary.version,
        current,
        summary.examples,
        rt.config.prune_threshold,
        rt.config.required_accuracy,
        summary.pruned,
        current and k.prune_due(world),
        summary.cv_accuracy_pruned,
    )


def overview(state: AppState, kb: str) -> dict[str, Any]:
    rt, base = _kb_page(state, kb)
    rt.prepare_reads(WORLDS)
    with rt.reading() as knowledge:
        summaries = knowledge.summaries(exact=False, newest=True)  # no CV under the lock
        prunes = [_prune_view(rt, knowledge, s, True) for s in summaries]
    last = from_store(
        lambda: queries.last_learned(state.db, kb), "when each world last learned",
        base["unavailable"],
    )  # fmt: skip
    return {
        **base,
        "folds": rt.config.cv_folds,
        "last_known": last is not None,
        "worlds": [
            {"s": s, "prune": p, "last_learned": None if last is None else last.get(s.world)}
            for s, p in zip(summaries, prunes, strict=True)
        ],
    }


@dataclass(frozen=True)
class WorldView:
    summary: WorldSummary
    rules_json: dict[str, Any]
    rules_text: str
    tree: dict[str, Any]
    cv: CVReport | None
    cv_computed: bool
    """False when the version's CV was not run for the page (a past version not asked for it,
    ``cv=1``): its accuracies are then not shown."""


def _world_view(k: KnowledgeBase, world: int, cv: bool, newest: bool = False) -> WorldView:
    """The world as the page shows it; with ``cv`` False it runs no cross-validation (the
    accuracies are shown only if already computed for the version): a past version's CV took
    seconds on every visit to its page, most of its cost. ``newest`` (the live knowledge base,
    under its lock) runs none either and shows the newest accuracies computed, of the version
    ``summary.cv_version`` says."""
    if newest:
        summary = k.summary(world, exact=False, newest=True)
        computed = summary.cv_version is not None or summary.examples < k.config.cv_folds
        rules_json = k.rules_json(world, cv=computed, newest=True)
        text = k.rules_text(world, newest=True) if computed else _rules_text(rules_json)
        report = k.cv_report(world, newest=True) if computed else None
        return WorldView(summary, rules_json, text, k.tree_json(world), report, computed)
    summary = k.summary(world, exact=cv)
    computed = cv or summary.cv_accuracy is not None or summary.examples < k.config.cv_folds
    rules_json = k.rules_json(world, cv=computed)
    if computed:
        text, report = k.rules_text(world), k.cv_report(world)
    else:
        text, report = _rules_text(rules_json), None
    return WorldView(summary, rules_json, text, k.tree_json(world), report, computed)


def _rules_text(rules_json: dict[str, Any]) -> str:
    """``rules_text`` rebuilt from a ``rules_json`` read without a CV (``cv=False``): the same
    lines, the header saying the accuracy was not computed rather than "n/a"."""
    header = RulesHeader(
        world=int(rules_json["world"]),
        kb=str(rules_json["kb"]),
        version=int(rules_json["version"]),
        examples=int(rules_json["examples"]),
        folds=int(rules_json["cv_folds"]),
        cv_accuracy=None,
        pruned=bool(rules_json.get("pruned")),
    ).text()
    header = header.replace("CV accuracy n/a", "CV accuracy not computed")
    lines = [RuleState.from_json(r).line() for r in rules_json.get("rules", [])]
    return "\n".join([header, *lines]) + "\n"


def _judged(kb: KnowledgeBase, experience: Experience) -> tuple[bool, int, str | None]:
    """What learning the experience did, and why an outcome was not useful (the history's
    column; a reported usefulness or cost is its own evidence)."""
    useful, examples = kb.learning_effect(experience)
    judged_outcome = not useful and experience.outcome is not None
    return useful, examples, kb.not_useful_because(experience) if judged_outcome else None


def world_page(
    state: AppState,
    kb: str,
    world: int,
    version: int | None,
    history_before: int | None,
    cv: bool = False,
) -> dict[str, Any]:
    """The world page; a past version runs its CV only when asked (``cv``)."""
    rt, base = _kb_page(state, kb)
    rt.prepare_read(world, version)  # its CV, run without holding the lock
    # the current version (the live knowledge base) shows its CV, run apart just above
    # (prepare_read); a past one (a knowledge base rebuilt from the log) only when asked
    shown, view = read_world(
        rt, world, version, lambda k: _world_view(k, world, cv, newest=k is rt.kb)
    )
    with rt.reading() as knowledge:
        # the page asked for the current version: the one read is it (a learn may land since)
        current = shown if version is None else max(shown, knowledge.version(world))
        prune = _prune_view(rt, knowledge, view.summary, shown == current)
        prune_changes = changes_by_version(knowledge.prune_states(world))
    rules = [{"state": RuleState.from_json(r), "json": r} for r in view.rules_json.get("rules", [])]
    # never versions newer than the one shown (a learn may land while the page is made)
    before = shown + 1 if history_before is None else min(history_before, shown + 1)
    history = from_store(
        lambda: queries.world_history(
            state.db, kb, world, HISTORY_PAGE, before, effect=functools.partial(_judged, rt.kb)
        ),
        "the version history",
        base["unavailable"],
    )
    older = history[-1].oldest_version if history and history[-1].oldest_version > 1 else None
    # the page of versions just above this one (the newest page needs no history_before)
    newer = None if before > shown or history is None else min(before + HISTORY_PAGE, shown + 1)
    return {
        **base,
        "world": world,
        "version": shown,
        "current": current,
        "is_current": shown == current,
        "summary": view.summary,
        "prune": prune,
        "prune_changes": prune_changes,
        "folds": rt.config.cv_folds,
        "header": view.rules_text.splitlines()[0] if view.rules_text else "",
        "rules_text": view.rules_text,
        "rules": rules,
        "legend": legend(rt.kb.space, world),
        "tree_svg": Markup(tree_svg(view.tree, _rule_texts(view.rules_json), link_rules=True)),
        "cv": view.cv,
        "cv_computed": view.cv_computed,
        "cv_text": view.cv.to_text() if view.cv is not None else "",
        "history": history,
        "older": older,
        "newer": newer,
        "history_before": before,
    }


def tree_document(state: AppState, kb: str, world: int, version: int | None) -> str:
    """The tree of a world (at ``version``) as a standalone SVG document."""
    rt = state.registry.get(kb)
    rt.prepare_read(world, version, report=False)
    _, (tree, rules) = read_world(
        rt, world, version, lambda k: (k.tree_json(world), k.rules_json(world, cv=False))
    )
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tree_svg(tree, _rule_texts(rules))


def diff_page(
    state: AppState, kb: str, world: int, v_from: int | None, v_to: int | None
) -> dict[str, Any]:
    rt, base = _kb_page(state, kb)
    with rt.reading() as knowledge:
        current = knowledge.version(world)
    if v_to is None:
        v_to = current
    if v_from is None:
        v_from = max(0, v_to - 1)
    rt.prepare_read(world, v_to, report=False)
    # ``to`` first: a ``to`` beyond the world's version is the error to report, not the
    # default ``from`` one below it
    _, after = read_world(rt, world, v_to, lambda k: k.rules_json(world, cv=False))
    _, before = read_world(rt, world, v_from, lambda k: k.rules_json(world, cv=False))
    with rt.reading() as knowledge:
        changes = between(knowledge.prune_states(world), v_from, v_to)
    return {
        **base,
        "world": world,
        "current": current,
        "from_version": v_from,
        "to_version": v_to,
        "diff": diff_rules(before, after),
        "pruned_from": bool(before.get("pruned")),
        "pruned_to": bool(after.get("pruned")),
        "prune_changes": changes,
    }


def decisions_page(state: AppState, kb: str) -> dict[str, Any]:
    _, base = _kb_page(state, kb)
    recent = from_store(
        lambda: queries.recent_decisions(state.db, kb, RECENT_DECISIONS),
        "the recent decisions",
        base["unavailable"],
    )
    return {**base, "recent": recent}


def _fuzzified_rows(fuzzified: dict[str, dict[str, float]]) -> list[dict[str, Any]]:
    rows = []
    for variable, memberships in fuzzified.items():
        best = max(memberships.values(), default=0.0)
        rows.append(
            {
                "variable": variable,
                "terms": [
                    {"term": t, "mu": mu, "strongest": mu > 0 and mu == best}
                    for t, mu in memberships.items()
                ],
            }
        )
    return rows


def decision_page(state: AppState, kb: str, decision_id: str) -> dict[str, Any]:
    rt, base = _kb_page(state, kb)
    found = state.registry.recorder.find(kb, decision_id)
    if found is None:
        raise NoPageError(f"no recorded decision {decision_id} in {kb!r}", "decisions")
    answer: dict[str, Any] = found.answer
    percept: dict[str, Any] = found.percept
    activation: dict[str, float] = {str(k): float(v) for k, v in answer["activation"].items()}
    output_set = None
    svg = None
    policy = rt.config.output_policy
    if rt.mode == "fuzzy" and activation:  # an over-general rule's decision has one too
        # the policy the knowledge base defuzzified with: the same set, the same centroid
        output_set = aggregate(rt.kb.space.turn, activation, policy)
        svg = Markup(output_set_svg(output_set, turn=answer.get("turn")))
    elif rt.mode == "crisp" and activation:
        svg = Markup(crisp_choice_svg(rt.kb.space.class_angles, activation, answer.get("term")))
    sensors = list(percept.get("sensors", []))
    rules = sorted(answer.get("rules", []), key=lambda r: -float(r.get("strength", 0.0)))
    unheld: list[str] = []
    marks = from_store(
        lambda: not_held(lambda: _rule_marks(rt, answer), unheld),
        "the rules' marks at that version",
        base["unavailable"],
    )
    weighted = rt.mode == "fuzzy" and rt.config.consequents == "frequency"
    rules = [
        {**r, **(marks or {}).get(str(r.get("id")), UNKNOWN_MARKS), "fires": _fires(r, weighted)}
        for r in rules
    ]
    return {
        **base,
        "decision_id": decision_id,
        "answer": answer,
        "percept": percept,
        "sensors": _sensor_cells(rt, sensors),
        "crisp_goal": (
            rt.kb.space.grl_value(float(percept["goal_angle"]))
            if rt.mode == "crisp" and isinstance(percept.get("goal_angle"), int | float)
            else None
        ),
        "crisp_threshold": rt.config.crisp_threshold,
        "uncertain_band": rt.config.uncertain_band,
        "fuzzified": _fuzzified_rows(answer.get("fuzzified", {})),
        "legend": legend(rt.kb.space, int(answer["world"])),
        "rules": rules,
        "activation": activation,
        "output_set": output_set,
        "output_svg": svg,
        "defuzzifier": rt.config.defuzzifier,
        "output_policy": policy,
        "consequents": rt.config.consequents,
        "over_general_rules": [r["id"] for r in rules if r.get("over_general")],
        "marks_read": marks is not None,
        "covering_inhibited": from_store(
            lambda: not_held(lambda: _covering_inhibited(rt, answer, percept), unheld),
            "which rules covered the percept at that version",
            base["unavailable"],
        )
        or [],
        "unheld": unheld[0] if unheld else None,
    }


def not_held(read: Callable[[], T], unheld: list[str]) -> T | None:
    """``read()`` of a decision's version, or None when this process does not hold that
    version (why added to ``unheld``): another replica learned and decided at it before this
    one caught up (``read_world``'s 404), or it lies past an event this release cannot apply
    (a refused world: ``WorldRefusedError``, ``EventRefusedError``). The decision is shown then,
    without what that version holds: the whole page was the 404 "w1 has no version 19 yet", or
    the refusal's 503, for a decision ``GET /decisions/{id}`` serves. Any other refusal (a
    snapshot that cannot be read or does not reproduce its hash) is the 503 page it is
    elsewhere, logged: it is no version held elsewhere but a store to look at."""
    try:
        return read()
    except HTTPException as exc:
        if exc.status_code != 404:
            raise
        why = str(exc.detail)
    except (WorldRefusedError, EventRefusedError) as exc:
        if isinstance(exc, WorldRefusedError) and exc.seq is None:
            raise  # a long catch-up's snapshot that cannot be read, wrapped: no event refused
        why = str(exc)
    if why not in unheld:
        unheld.append(why)
    return None


def _sensor_cells(rt: KBRuntime, sensors: list[Any]) -> list[dict[str, Any]]:
    """Each reading, and in crisp mode the Y/N a decision reads it as (the bare threshold)."""
    crisp = rt.mode == "crisp"
    threshold = rt.config.crisp_threshold
    return [
        {
            "name": f"S{i}",
            "reading": v,
            "symbol": crisp_symbol(int(v), threshold) if crisp and isinstance(v, int) else None,
        }
        for i, v in enumerate(sensors)
    ]


UNKNOWN_MARKS = {"over_general": False, "inhibited": False, "marks_known": False}


def _rule_marks(rt: KBRuntime, answer: dict[str, Any]) -> dict[str, dict[str, bool]]:
    """The marks (over-general, inhibited) of the deciding world's rules at the version that
    decided, by rule id: the answer names its rules, not what the world thought of them. They
    come from the view decisions use (``decision_rules``: no CV, so no wait on the lock); at a
    past version, from that version rebuilt, whose view may be pruned where the live one was
    not: a fired rule it does not hold has unknown marks (``UNKNOWN_MARKS``)."""
    world, version = answer.get("knowledge_world"), answer.get("version")
    if not isinstance(world, int) or not isinstance(version, int):
        return {}
    _, rules = read_world(rt, world, version, lambda k: k.decision_rules(world))
    return {
        r.id: {"over_general": r.over_general, "inhibited": r.inhibited, "marks_known": True}
        for r in rules
    }


def _covering_inhibited(
    rt: KBRuntime, answer: dict[str, Any], percept: dict[str, Any]
) -> list[dict[str, Any]]:
    """For a decision that explored because no world answered (``no_knowledge``): the rules of
    the percept's world, at the version that decided, that cover the percept but are inhibited
    (§5.9: kept in the tree, never fired), the reason that world gave no answer. A rule covers
    it when, in fuzzy mode, each of its conditions allows a term of non-zero membership among
    the recorded fuzzified values (§7.8.1), in crisp mode when the percept's Y/N reading meets
    them (§5.8)."""
    if answer.get("explore_reason") != "no_knowledge":
        return []
    world, version = answer.get("world"), answer.get("version")
    if not isinstance(world, int) or not isinstance(version, int) or version == 0:
        return []
    _, rules = read_world(rt, world, version, lambda k: k.rules_json(world, cv=False)["rules"])
    if rt.mode == "fuzzy":
        mu: dict[str, dict[str, float]] = answer.get("fuzzified") or {}

        def allows(c: dict[str, Any]) -> bool:
            terms = mu.get(c["variable"])
            return terms is not None and any(terms.get(t, 0.0) > 0.0 for t in c["allowed"])
    else:
        reading = rt.kb.space.crisp_instance(percept_from_dict(percept), world)

        def allows(c: dict[str, Any]) -> bool:
            return reading.get(c["variable"]) in c["allowed"]

    return [r for r in rules if r["inhibited"] and all(allows(c) for c in r["conditions"])]


def _fires(rule: dict[str, Any], weighted: bool) -> dict[str, float]:
    """The strength each class of a fired rule contributes (eq 7.9's h before the max): the
    rule's strength, times the class's count over the leaf's largest count when the knowledge
    base weighs its consequents by frequency (``consequents="frequency"``).

    >>> _fires({"strength": 0.8, "classes": {"TLE": 0.5, "TSR": 0.25}}, True)
    {'TLE': 0.8, 'TSR': 0.4}
    """
    strength = float(rule.get("strength", 0.0))
    classes = {str(c): float(f) for c, f in rule.get("classes", {}).items()}
    top = max(classes.values(), default=0.0)
    if not weighted or top <= 0.0:
        return dict.fromkeys(classes, strength)
    return {c: strength * f / top for c, f in classes.items()}
