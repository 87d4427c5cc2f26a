"""The knowledge base: one tree per world, decide / learn / unlearn, rules (§4.7, §5.6, §7).

>>> from service.core.percepts import Percept
>>> kb = KnowledgeBase()
>>> p = Percept((0, 0, 0, 0, 0, 0), 30.0)
>>> kb.decide(p).explore
True
>>> kb.learn(Experience(p, "TSL", useful=True)).version
1
>>> d = kb.decide(p)
>>> d.world, d.term, round(d.turn, 1), d.fired_rules[0].rule_id
(0, 'TSL', 30.0, 'w0:dfe88090')
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from service.core.fuzzy.defuzzifiers import defuzzifier_named
from service.core.fuzzy.engine import MamdaniEngine
from service.core.fuzzy.fll import to_fll
from service.core.fuzzy.rules import Rule
from service.core.fuzzy.variables import LinguisticVariable
from service.core.iti import CVReport, ITITree
from service.core.knowledge.config import KBConfig
from service.core.knowledge.crisp import choose_class, decision_seed
from service.core.knowledge.defuzzify import TurnDefuzzifier
from service.core.knowledge.encoding import WALL_LOC_TERMS, WALL_ROWS, FeatureSpace
from service.core.knowledge.inhibition import RuleRecord
from service.core.knowledge.oscillation import OscillationTracker
from service.core.knowledge.propagation import search_order
from service.core.knowledge.pruning import PruneState, decide_pruning, needs_cv
from service.core.knowledge.serialize import (
    KB_FORMAT,
    KB_FORMAT_VERSION,
    check_kb_document,
    prune_states_from_json,
    prune_states_to_json,
)
from service.core.knowledge.types import (
    WORLDS,
    Decision,
    Experience,
    FiredRule,
    FuzzifiedBuilder,
    LearnResult,
    WorldSummary,
    check_world,
    fast_decision,
    fast_fired_rule,
)
from service.core.knowledge.wall_following import (
    band_not_useful_because,
    wall_following_not_useful_because,
)
from service.core.knowledge.world import CVJob, PruneJob, World, relative_frequencies
from service.core.percepts import Percept, group_cover
from service.core.reward import cost as step_cost
from service.core.reward import not_useful_because
from service.core.rules import (
    FAILED_PREFIX,
    RulesHeader,
    RuleView,
    failure_label,
    path_conditions,
    rule_id,
)
from service.core.rules import rules_json as render_rules_json
from service.core.rules import rules_text as render_rules_text


class KnowledgeBase:
    """The hierarchical learner of the thesis, in-process (no web, no database)."""

    def __init__(self, config: KBConfig | None = None, name: str = "default") -> None:
        if not isinstance(name, str) or not name:
            raise ValueError("name must be a non-empty string")
        if config is not None and not isinstance(config, KBConfig):
            raise ValueError(
                f"config must be a KBConfig (KBConfig.from_json for a JSON object), got "
                f"{type(config).__name__}"
            )
        self.config = config if config is not None else KBConfig()
        self.name = name
        self.space = FeatureSpace(self.config)
        self.tracker = OscillationTracker(self.config)
        self._worlds: dict[int, World] = {}
        self._empty: dict[int, World] = {}
        self._defuzzifier = defuzzifier_named(self.config.defuzzifier)
        self._turns = TurnDefuzzifier(self.space.turn, self._defuzzifier, self.config.output_policy)
        # activation tuple -> (turn, term): defuzzification is a pure function of it
        self._crisp_memo: dict[
            tuple[float, ...], tuple[float, str, tuple[tuple[str, float], ...]] | None
        ] = {}
        self._domains = {f: self.space.domain(f) for f in self.space.feature_names(4)}

    @property
    def mode(self) -> str:
        return self.config.mode

    # -- worlds ----------------------------------------------------------------------------
    def _world(self, world: int) -> World:
        """The world, created on first use."""
        w = self._worlds.get(world)
        if w is None:
            w = self._worlds[world] = World(world, self.space, self.config)
        return w

    def _peek(self, world: int) -> World:
        """The world if it exists, else an unregistered empty one (reads never create)."""
        check_world(world)
        w = self._worlds.get(world)
        if w is None:
            w = self._empty.get(world)
            if w is None:
                w = self._empty[world] = World(world, self.space, self.config)
        return w

    def worlds(self) -> tuple[int, ...]:
        """Worlds that have a tree (were used), sorted."""
        return tuple(sorted(self._worlds))

    def world_of_percept(self, percept: Percept) -> int:
        """4 when the percept carries ``wall_side``, else its sensor-group world."""
        if percept.wall_side is not None:
            return 4
        return self.space.world_of_sensors(percept.sensors)

    def world_of_experience(self, experience: Experience) -> int:
        """The one world an experience belongs to (4 if ``percept.wall_side`` is set)."""
        return self.world_of_percept(experience.percept)

    def version(self, world: int) -> int:
        return self._peek(world).version

    def examples(self, world: int) -> int:
        """Training examples in the world's tree (no view is built, no CV run)."""
        return self._peek(world).examples

    def forget_robots(self) -> None:
        """Drop every robot's oscillation state (per robot, in memory only, §4.3.2): what a
        restart knows of the robots, whichever way its worlds were loaded. The tracker's cap
        (``max_robots``, ``FDT_MAX_ROBOTS`` in the service) is kept."""
        self.tracker = OscillationTracker(self.config, self.tracker.max_robots)

    def check_experience(self, experience: Experience) -> int:
        """The world ``learn`` files ``experience`` under; ValueError wherever ``learn`` would
        raise one. Changes nothing.

        >>> from service.core.percepts import Percept
        >>> kb = KnowledgeBase()
        >>> kb.check_experience(Experience(Percept((0,) * 6, 30.0), "TSL", useful=True))
        0
        >>> kb.check_experience(Experience(Percept((0,) * 6, 30.0), "L", useful=True))
        Traceback (most recent call last):
        ...
        ValueError: action 'L' is not a class of this fuzzy knowledge base (TLB, TLE, TSL, ...)
        """
        return self._prepare(experience)[0]

    # -- decide ----------------------------------------------------------------------------
    def decide(self, percept: Percept) -> Decision:
        """The turn for a percept, with the rules that produced it (§5.6, §7.8)."""
        if not isinstance(percept, Percept):
            raise ValueError("percept must be a Percept")
        sensors = percept.sensors
        fuzzy = self.mode == "fuzzy"
        if percept.robot_id is None and percept.wall_side is None:
            side = None  # what the tracker answers for an unknown robot off the wall
        else:
            side = self.tracker.switch(
                percept.robot_id,
                percept.wall_side,
                sensors,
                percept.goal_angle,
                self._detecting(sensors),
                percept.goal_distance,
            )
        if side is not None:
            world = 4
            if percept.wall_side != side:
                percept = dataclasses.replace(percept, wall_side=side)
        else:
            if fuzzy:
                bits = self.space._detect_bits
                s0, s1, s2, s3, s4, s5 = sensors
                world = self.space.cover_of_bits[
                    bits[0][s0]
                    | bits[1][s1]
                    | bits[2][s2]
                    | bits[3][s3]
                    | bits[4][s4]
                    | bits[5][s5]
                ]
            else:
                world = group_cover(self._detecting(sensors))
            if percept.wall_side is not None:
                percept = dataclasses.replace(percept, wall_side=None)
        if not fuzzy:
            for k in _SEARCH_ORDERS[world]:
                w = self._worlds.get(k)
                if w is None or w.tree.size == 0:
                    continue
                decision = self._decide_crisp(w, percept, world)
                if decision is not None:
                    return decision
            return self._explore(world, percept, {})
        return self._decide_fuzzy(percept, world)

    def decide_batch(self, percepts: Sequence[Percept]) -> list[Decision]:
        """``[self.decide(p) for p in percepts]``, in order, decision for decision (the
        service's batch path): in fuzzy mode a percept that needs no oscillation tracking (no
        ``robot_id``, no ``wall_side``; nothing of its decision depends on the percepts before
        it) has its world found and its tree fired here directly, as ``decide`` does for it;
        the others go through ``decide`` itself, in their order
        (``tests/core/knowledge/test_decide_batch.py`` checks the equality)."""
        if any(not isinstance(p, Percept) for p in percepts):
            raise ValueError("percepts must be Percepts")
        decide = self.decide
        if self.mode != "fuzzy":
            return [decide(p) for p in percepts]
        b0, b1, b2, b3, b4, b5 = self.space._detect_bits
        cover = self.space.cover_of_bits
        fuzzy = self._decide_fuzzy
        out: list[Decision] = []
        append = out.append
        for p in percepts:
            if p.robot_id is not None or p.wall_side is not None:
                append(decide(p))
                continue
            s0, s1, s2, s3, s4, s5 = p.sensors
            append(fuzzy(p, cover[b0[s0] | b1[s1] | b2[s2] | b3[s3] | b4[s4] | b5[s5]]))
        return out

    def _explore(
        self,
        world: int,
        percept: Percept,
        fuzzified: dict[str, dict[str, float]] | FuzzifiedBuilder,
    ) -> Decision:
        return fast_decision(
            world,
            None,
            False,
            True,
            "no_knowledge",
            None,
            None,
            percept.wall_side,
            (),
            self.version(world),
            fuzzified,
            {},
        )

    def _detecting(self, sensors: tuple[int, ...]) -> list[int]:
        space = self.space
        if self.mode == "fuzzy":
            table = space._detects
            return [i for i, v in enumerate(sensors) if table[i][v]]
        c = self.config
        return [i for i, v in enumerate(sensors) if v > c.crisp_threshold + c.uncertain_band]

    def _decide_fuzzy(self, percept: Percept, world: int) -> Decision:
        """Fuzzify once (table rows per reading, trapezoids for GRL), fire the usable active
        paths of the first world that has any, aggregate by max (eq 7.9), defuzzify (memoised
        per exact activation tuple)."""
        space = self.space
        tables = space._tables
        mask_tables = space._masks
        s0, s1, s2, s3, s4, s5 = percept.sensors
        goal, goal_mask = space.goal_row(percept.goal_angle)
        side = percept.wall_side
        rows = [
            tables[0][s0],
            tables[1][s1],
            tables[2][s2],
            tables[3][s3],
            tables[4][s4],
            tables[5][s5],
            goal,
            WALL_ROWS[side],
        ]
        fuzzified: FuzzifiedBuilder = (space.fuzzified_of, (world, percept.sensors, goal, side))
        masks = (
            mask_tables[0][s0]
            | mask_tables[1][s1] << 8
            | mask_tables[2][s2] << 16
            | mask_tables[3][s3] << 24
            | mask_tables[4][s4] << 32
            | mask_tables[5][s5] << 40
            | goal_mask << 48
            | _WALL_MASKS[side] << 56
        )  # packed, 8 bits per input (inference.pack_masks)
        maxima = space._row_max
        row_max = (
            maxima[0][s0],
            maxima[1][s1],
            maxima[2][s2],
            maxima[3][s3],
            maxima[4][s4],
            maxima[5][s5],
            max(goal),
            1.0,
        )
        n_classes = len(space.classes)
        for k in _SEARCH_ORDERS[world]:
            w = self._worlds.get(k)
            if w is None or w.tree.size == 0:
                continue
            view = w.decision_view()
            active = view.firing.fire(rows, masks, row_max)
            if not active:
                continue
            ids = view.rule_ids
            texts = view.texts
            freqs = view.frequencies
            class_indices = view.class_indices
            flags = view.over_general
            over_general = False
            h = [0.0] * n_classes
            fired = []
            weights = view.class_weights
            for i, s in active:
                fired.append(fast_fired_rule(ids[i], k, texts[i], s, freqs[i].copy()))
                if flags[i]:
                    over_general = True
                if weights is None:
                    for j in class_indices[i]:
                        if s > h[j]:
                            h[j] = s
                else:
                    for j, weight in zip(class_indices[i], weights[i], strict=True):
                        v = s * weight
                        if v > h[j]:
                            h[j] = v
            crisp = self._defuzzified(h)
            if crisp is None:
                if not over_general:
                    continue
                return fast_decision(
                    world,
                    k,
                    k != world,
                    True,
                    "over_general",
                    None,
                    None,
                    side,
                    tuple(fired),
                    w.version,
                    fuzzified,
                    {},
                )
            turn, term, activation = crisp
            return fast_decision(
                world,
                k,
                k != world,
                over_general,
                "over_general" if over_general else None,
                turn,
                term,
                side,
                tuple(fired),
                w.version,
                fuzzified,
                dict(activation),
            )
        return self._explore(world, percept, fuzzified)

    def _defuzzified(
        self, h: list[float]
    ) -> tuple[float, str, tuple[tuple[str, float], ...]] | None:
        """Turn, its strongest term and the non-zero activations of an activation vector
        (seam policy, then the configured defuzzifier), memoised by the exact tuple."""
        key = tuple(h)
        memo = self._crisp_memo
        crisp = memo.get(key, _MISSING)
        if crisp is not _MISSING:
            return crisp  # type: ignore[return-value]
        turns = self._turns
        turn = turns.crisp_of_floats(h)  # h is this method's floats: no check
        terms = self.space.classes
        crisp = (
            None
            if turn is None
            else (
                turn,
                terms[turns.strongest(turn)],
                tuple([(t, v) for t, v in zip(terms, h, strict=True) if v > 0.0]),
            )
        )
        if len(memo) >= _CRISP_MEMO_SIZE:
            memo.clear()
        memo[key] = crisp
        return crisp

    def _decide_crisp(self, w: World, percept: Percept, world: int) -> Decision | None:
        view = w.decision_view()
        instance = self.space.crisp_instance(percept, w.number)
        found = w.tree.classify(instance)
        if not found.distribution:
            return None
        rid = rule_id(w.number, path_conditions(found.path, self._domains))
        rule = view.by_id.get(rid)
        if rule is None or rule.inhibited:  # None: every class failed in the leaf (w4_failures)
            return None
        fired = (FiredRule(rule.id, w.number, view.texts[rule.number - 1], 1.0, rule.frequencies),)
        common: dict[str, Any] = {
            "world": world,
            "knowledge_world": w.number,
            "propagated": w.number != world,
            "wall_side": percept.wall_side,
            "fired_rules": fired,
            "version": w.version,
            "fuzzified": {},
        }
        seed = decision_seed(self.config.seed, w.number, w.version, percept)
        choice = choose_class(rule.classes, seed)
        return Decision(
            explore=rule.over_general,
            explore_reason="over_general" if rule.over_general else None,
            turn=self.space.class_angles[choice],
            term=choice,
            activation=rule.frequencies,
            **common,
        )

    # -- learn -----------------------------------------------------------------------------
    def _assess(self, experience: Experience, world: int) -> tuple[bool, float | None]:
        reason, c = self._judge(experience, world)
        return reason is None, c

    def _judge(self, experience: Experience, world: int) -> tuple[str | None, float | None]:
        """Why the experience is not useful (None: it is useful), and its cost (eq 4.9) when
        known: as reported; else eq 4.10, the near-miss rule, or in w4 the wall rule."""
        if experience.useful is not None:
            return (None if experience.useful else "reported not useful"), None
        if experience.cost is not None:
            c = float(experience.cost)
            return (None if c >= 0.0 else "reported cost < 0"), c
        outcome = experience.outcome
        assert outcome is not None
        c = step_cost(outcome)
        if world == 4:
            side = experience.percept.wall_side
            assert side is not None
            if self.config.w4_usefulness == "band":
                turn = self._turn_of(experience.action)
                sensors = experience.percept.sensors
                return band_not_useful_because(sensors, turn, outcome, side, self.config), c
            return wall_following_not_useful_because(outcome, side, self.config), c
        after = outcome.sensors_after
        near = self.config.near_miss_reading
        if not outcome.collided and after is not None and max(after) >= near:
            closest = max(range(len(after)), key=after.__getitem__)
            return (
                f"near miss (S{closest} read {after[closest]} after the step, {near} or more)",
                c,
            )
        return not_useful_because(outcome), c

    def _turn_of(self, action: str | float) -> float:
        """An action's turn in degrees: a class term's angle (refused as ``class_of`` does
        when it is no class of this knowledge base), a number as is."""
        if isinstance(action, str):
            return self.space.class_angles[self.space.class_of(action)]
        return float(action)

    def not_useful_because(self, experience: Experience) -> str | None:
        """Why ``learn`` judges ``experience`` not useful (reported so; eq 4.10 and its edge
        cases; the near-miss rule; in w4 the wall rule, §7.12); None when it is useful.

        >>> from service.core.percepts import Percept, Point, Pose
        >>> from service.core.reward import Outcome
        >>> kb = KnowledgeBase(KBConfig(near_miss_reading=900))
        >>> near = Outcome(Pose(0, 0, 0), Pose(0.01, 0, 0), Point(1, 0), sensors_after=(950,) * 6)
        >>> kb.not_useful_because(Experience(Percept((0,) * 6, 0.0), "TFW", outcome=near))
        'near miss (S0 read 950 after the step, 900 or more)'
        """
        return self._judge(experience, self.world_of_experience(experience))[0]

    def _prepare(
        self, experience: Experience
    ) -> tuple[int, bool, float | None, str, list[dict[str, str]], list[str]]:
        if not isinstance(experience, Experience):
            raise ValueError("experience must be an Experience")
        world = self.world_of_experience(experience)
        useful, c = self._assess(experience, world)
        label = self.space.class_of(experience.action)
        instances = self.space.training_instances(experience.percept, world)
        prefix = f"w{world}:"
        own_rules = sorted(r for r in experience.fired_rules if r.startswith(prefix))
        return world, useful, c, label, instances, own_rules

    def learn(self, experience: Experience) -> LearnResult:
        """One learning event of the experience's world: a useful experience grows its tree
        (with ``learn_policy="new"`` only when it did not follow that world's own rules, §5.6
        step 6), a useless one is forgotten (with ``w4_failures="learn"``, in w4 it is added
        under its failure label, ``rules.failure_label``); either way the fired rules of that
        world get the outcome (§4.5, §5.5.2, §5.9) and the world's version goes up by one."""
        world, useful, c, label, instances, own_rules = self._prepare(experience)
        w = self._world(world)
        added = self._tree_label(world, useful, own_rules, label, experience)
        grows = added is not None
        if added is not None:
            for inst in instances:
                w.tree.add(inst, added)
        for rid in own_rules:
            w.records[rid] = w.records.get(rid, _EMPTY_RECORD).add(useful)
        w.touch()
        percept = experience.percept
        if percept.robot_id is not None:
            turn = (
                self.space.class_angles[label]
                if isinstance(experience.action, str)
                else float(experience.action)
            )
            progress = experience.outcome.progress if experience.outcome is not None else None
            self.tracker.observe(percept.robot_id, turn, progress, useful)
        return LearnResult(True, grows, useful, c, world, w.version, w.examples)

    def learning_effect(self, experience: Experience) -> tuple[bool, int]:
        """What learning ``experience`` does to its world, from the experience and the
        configuration alone: whether it is useful (eq 4.10, the near-miss and w4 rules) and how
        many examples it adds to the tree (0 when it is not useful or, with
        ``learn_policy="new"``, when it followed that world's own rules, §5.6 step 6; a w4 step
        judged not useful adds its examples under its failure label with
        ``w4_failures="learn"``).

        >>> from service.core.percepts import Percept
        >>> kb = KnowledgeBase()
        >>> kb.learning_effect(Experience(Percept((0,) * 6, 30.0), "TSL", useful=True))
        (True, 1)
        """
        world, useful, _, label, instances, own_rules = self._prepare(experience)
        added = self._tree_label(world, useful, own_rules, label, experience)
        return useful, 0 if added is None else len(instances)

    def _grows(self, useful: bool, own_rules: list[str]) -> bool:
        """Whether a useful learning event adds its examples to the tree (``learn_policy``)."""
        return useful and (self.config.learn_policy == "all" or not own_rules)

    def _tree_label(
        self, world: int, useful: bool, own_rules: list[str], label: str, experience: Experience
    ) -> str | None:
        """The label a learning event adds its examples to the tree under: its class when it
        grows the tree (``_grows``), its failure label for a w4 step judged not useful with
        ``w4_failures="learn"`` (with ``"contact"`` only one that ended in contact: collided,
        or some reading ``wall_too_close`` or more after it) whatever ``learn_policy`` (a
        failure is evidence, not the decided answer echoed back), None when it adds none."""
        if self._grows(useful, own_rules):
            return label
        policy = self.config.w4_failures
        if useful or world != 4 or policy == "ignore":
            return None
        if policy == "contact":
            outcome = experience.outcome
            if outcome is None:
                return None
            after = outcome.sensors_after
            near = after is not None and max(after) >= self.config.wall_too_close
            if not (outcome.collided or near):
                return None
        return failure_label(label)

    def unlearn(self, experience: Experience) -> LearnResult:
        """The exact inverse of ``learn`` (removes its examples, takes back its rule
        evidence); itself a learning event (version + 1). Oscillation state is untouched."""
        world, useful, c, label, instances, own_rules = self._prepare(experience)
        w = self._worlds.get(world)
        if w is None or w.version == 0:  # (a prune state set creates the world at version 0)
            raise ValueError(f"nothing was learned in w{world}: cannot unlearn")
        new_records = dict(w.records)
        for rid in own_rules:
            new_records[rid] = new_records.get(rid, _EMPTY_RECORD).add(useful, sign=-1)
        removed: list[dict[str, str]] = []
        added = self._tree_label(world, useful, own_rules, label, experience)
        if added is not None:
            try:
                for inst in instances:
                    w.tree.remove(inst, added)
                    removed.append(inst)
            except KeyError:
                for inst in removed:
                    w.tree.add(inst, added)
                w.drop_views()  # the same content, but restructured: other node objects
                raise ValueError(
                    f"experience was never learned in w{world}: its example is not in the tree"
                ) from None
        w.records = {rid: r for rid, r in new_records.items() if r.useful or r.harmful}
        w.touch()
        return LearnResult(True, False, useful, c, world, w.version, w.examples)

    def rebuild_world(self, world: int, history: Iterable[tuple[str, Experience]]) -> None:
        """Set ``world`` to the state that ``learn`` (kind ``"learn"``) and ``unlearn``
        (``"unlearn"``) of ``history``, in order, leave it in from empty, with its tree built in
        one batch: ITI's tree is the same for the same examples in any order (Utgoff 1997),
        and rule evidence only adds up, so only the version needs the order. Much faster than
        the events one by one when they are many (start-up verification, past versions);
        ``HistoryError`` (a ValueError naming the item's position) where ``learn`` or
        ``unlearn`` would raise one, or for a kind that is neither (nothing is changed then).
        Oscillation state is untouched, as it is not part of a world's state.

        >>> from service.core.percepts import Percept
        >>> one, two = (Experience(Percept((0,) * 6, a), "TSL", useful=True) for a in (30, 60))
        >>> kb, step = KnowledgeBase(), KnowledgeBase()
        >>> kb.rebuild_world(0, [("learn", one), ("learn", two), ("unlearn", one)])
        >>> for e in (one, two):
        ...     _ = step.learn(e)
        >>> _ = step.unlearn(one)
        >>> kb.content_hash(0) == step.content_hash(0), kb.version(0)
        (True, 3)
        """
        check_world(world)
        empty = World(world, self.space, self.config)
        features = empty.features
        counts: dict[tuple[tuple[str, ...], str], int] = {}
        records: dict[str, RuleRecord] = {}
        version = 0
        for index, (kind, experience) in enumerate(history):
            try:
                if kind not in ("learn", "unlearn"):
                    raise ValueError(f"history kind must be learn or unlearn, got {kind!r}")
                w, useful, _, label, instances, own_rules = self._prepare(experience)
                if w != world:
                    raise ValueError(f"an experience of w{w} in the history of w{world}")
                sign = 1 if kind == "learn" else -1
                if sign < 0 and version == 0:
                    raise ValueError(f"nothing was learned in w{world}: cannot unlearn")
                for rid in own_rules:
                    records[rid] = records.get(rid, _EMPTY_RECORD).add(useful, sign=sign)
                added = self._tree_label(world, useful, own_rules, label, experience)
                if added is not None:
                    for inst in instances:
                        key = (tuple(inst[f] for f in features), added)
                        n = counts.get(key, 0) + sign
                        if n < 0:
                            raise ValueError(
                                f"experience was never learned in w{world}: its example is not "
                                "in the tree"
                            )
                        counts[key] = n
            except ValueError as exc:
                raise HistoryError(index, str(exc)) from exc
            version += 1
        examples = [
            (dict(zip(features, values, strict=True)), label)
            for (values, label), n in sorted(counts.items())
            for _ in range(n)
        ]
        tree = ITITree.batch(empty.tree.attributes, examples, self.config.metric)
        kept = {rid: r for rid, r in records.items() if r.useful or r.harmful}
        self._world(world).replace(tree, kept, version)

    def adopt_world(self, world: int, source: KnowledgeBase) -> None:
        """Take ``world``'s tree, rule records and version from ``source`` (a knowledge base of
        an equal configuration, e.g. one that ``rebuild_world`` built apart), keeping this
        world's prune decisions; ``source`` must not use that world afterwards (its tree is
        taken, not copied). Cheaper than ``load_world(source.world_to_json(world))``.

        >>> from service.core.percepts import Percept
        >>> built, live = KnowledgeBase(), KnowledgeBase()
        >>> built.rebuild_world(0, [("learn", Experience(Percept((0,) * 6, 30), "TSL", True))])
        >>> expected = built.content_hash(0)
        >>> live.adopt_world(0, built)
        >>> live.content_hash(0) == expected, live.version(0)
        (True, 1)
        """
        check_world(world)
        if source.config != self.config:
            raise ValueError("adopt_world: the source knowledge base has another configuration")
        taken = source._peek(world)
        self._world(world).replace(taken.tree, dict(taken.records), taken.version)

    def learn_vectors(
        self, world: int, vectors: Iterable[tuple[Mapping[str, str], str]]
    ) -> LearnResult:
        """Import labelled training vectors (e.g. Appendix C) straight into a world's tree.

        Each vector maps every feature of the world to one of its values (term labels in
        fuzzy mode) and is one learning event, as if a useful experience had produced it.
        """
        check_world(world)
        names = self.space.feature_names(world)
        checked: list[tuple[dict[str, str], str]] = []
        for i, (features, label) in enumerate(vectors):
            if set(features) != set(names):
                raise ValueError(f"vectors[{i}] must give exactly the features {', '.join(names)}")
            for f in names:
                if features[f] not in self.space.domain(f):
                    raise ValueError(f"vectors[{i}].{f}: {features[f]!r} is not a value of {f}")
            checked.append((dict(features), self.space.class_of(label)))
        w = self._world(world)
        for features, label in checked:
            w.tree.add(features, label)
            w.touch()
        return LearnResult(True, bool(checked), True, None, world, w.version, w.examples)

    # -- reading ---------------------------------------------------------------------------
    def rules(self, world: int) -> list[RuleView]:
        """Every rule of a world with its marks, numbered in leaf order."""
        return list(self._peek(world).view().rules)

    def decision_rules(self, world: int) -> list[RuleView]:
        """The rules decisions use now, with their marks: the same as ``rules`` (both use the
        world's prune state in use), from the decide path's cached view; it never runs a CV."""
        return list(self._peek(world).decision_view().rules)

    def _header(self, world: int, cv: bool = True, newest: bool = False) -> RulesHeader:
        w = self._peek(world)
        shown = w.shown_at(compute=not newest, newest=newest) if cv else None
        report = None if shown is None or shown[1] is None else shown[1][shown[2]]
        return RulesHeader(
            world=world,
            kb=self.name,
            version=w.version,
            examples=w.examples,
            folds=self.config.cv_folds,
            cv_accuracy=None if report is None else report.mean.accuracy,
            pruned=w.view().pruned,
            cv_version=None if shown is None or report is None else shown[0],
        )

    def rules_text(self, world: int, newest: bool = False) -> str:
        """Header line and one IF-THEN line per rule (DESIGN §3.9). ``newest=True`` runs no
        cross-validation: the header gives the newest CV accuracy computed, labelled with its
        version when that is an earlier one (``World.shown_at``)."""
        return render_rules_text(
            self._header(world, newest=newest), self.rules(world), self._domains
        )

    def rules_json(self, world: int, cv: bool = True, newest: bool = False) -> dict[str, Any]:
        """The rules for programs: ids, conditions, classes, frequencies, cover, marks;
        ``cv=False`` leaves the header's ``cv_accuracy`` None rather than cross-validate for
        it (a diff compares rules only); ``newest`` as for ``rules_text``."""
        return render_rules_json(self._header(world, cv, newest), self.rules(world), self._domains)

    def fuzzy_engine(self, world: int) -> MamdaniEngine:
        """A Mamdani engine holding the world's rules (inhibited ones disabled)."""
        if self.mode != "fuzzy":
            raise ValueError("a fuzzy engine exists only for a fuzzy knowledge base (mode='fuzzy')")
        check_world(world)
        inputs = [self._variable(f) for f in self.space.feature_names(world)]
        order = self.space.turn.term_names.index
        weighted = self.config.consequents == "frequency"
        rules = []
        for r in self.rules(world):
            classes = tuple(sorted(r.classes, key=order))
            weights = relative_frequencies(r.classes) if weighted else None
            rules.append(
                Rule(
                    r.conditions,
                    classes,
                    name=r.id,
                    enabled=not r.inhibited,
                    weights=None if weights is None else tuple(weights[c] for c in classes),
                )
            )
        return MamdaniEngine(
            inputs,
            self.space.turn,
            rules,
            self._defuzzifier,
            seam=self.config.output_policy,
            name=f"w{world}",
        )

    def _variable(self, feature: str) -> LinguisticVariable:
        if feature == "GRL":
            return self.space.grl
        if feature == "WallLoc":
            from service.core.fuzzy.defaults import wall_loc_variable

            v = wall_loc_variable()
            assert tuple(v.term_names) == WALL_LOC_TERMS
            return v
        return self.space.distance[int(feature[1:])]

    def rules_fll(self, world: int) -> str:
        """The world's rules as an FLL engine that fuzzylite can load and run (fuzzy mode)."""
        return to_fll(self.fuzzy_engine(world))

    def tree_json(self, world: int) -> dict[str, Any]:
        """The tree of the current view: tests, class counts, rule ids and marks at leaves."""
        w = self._peek(world)
        view = w.view()
        by_leaf = {leaf_id: view.rules[i] for leaf_id, i in view.leaf_rule.items()}

        def walk(node: Any) -> dict[str, Any]:
            counts = node.class_counts
            out: dict[str, Any] = {"n": sum(counts.values()), "class_counts": counts}
            if any(c.startswith(FAILED_PREFIX) for c in counts):
                k = len(FAILED_PREFIX)
                out["class_counts"] = {c: n for c, n in counts.items() if c[:k] != FAILED_PREFIX}
                out["failed"] = {c[k:]: n for c, n in counts.items() if c[:k] == FAILED_PREFIX}
            test = node.test
            if test is None:
                rule = by_leaf.get(id(node))
                if rule is not None:
                    out.update(
                        rule_id=rule.id,
                        rule=rule.label,
                        inhibited=rule.inhibited,
                        over_general=rule.over_general,
                    )
                return out
            out["test"] = {"attribute": test.attribute, "value": test.value}
            out["true"] = walk(node.true_branch)
            out["false"] = walk(node.false_branch)
            return out

        return {
            "kb": self.name,
            "world": world,
            "version": w.version,
            "examples": w.examples,
            "pruned": view.pruned,
            "features": list(w.features),
            "root": walk(w.tree.root),
        }

    def cv_report(self, world: int, newest: bool = False) -> CVReport | None:
        """The world's n-fold CV report (Appendix B layout via ``to_text()``); ``newest=True``
        runs no CV: the newest report computed, of the version ``cv_version`` says."""
        if not newest:
            return self._peek(world).cv_report()
        shown = self._peek(world).shown_at(compute=False, newest=True)
        return None if shown is None or shown[1] is None else shown[1][shown[2]]

    def cv_jobs(
        self, worlds: Iterable[int] = WORLDS, report: bool = True
    ) -> list[tuple[int, CVJob]]:
        """The cross-validations that reading these worlds now would run (``World.cv_job``;
        ``report=False``: for reads without CV accuracy), to be run apart (``CVJob.run``) and
        handed back with ``accept_cv``."""
        return [(w, job) for w in worlds if (job := self._peek(w).cv_job(report)) is not None]

    def accept_cv(self, world: int, job: CVJob, reports: dict[bool, CVReport]) -> None:
        """Keep the reports of a ``cv_jobs`` job for the world's reads (dropped when the world
        has moved on)."""
        self._peek(world).accept_cv(job, reports)

    def summary(self, world: int, exact: bool = True, newest: bool = False) -> WorldSummary:
        """One world at a glance. ``exact=False`` runs no cross-validation (for frequent
        callers): ``cv_accuracy`` and ``cv_accuracy_pruned`` are given only when already
        computed for this version, or, with ``newest``, the newest ones computed for an
        earlier version; ``cv_version`` says which version they belong to. ``pruned`` is the
        prune state in use either way."""
        w = self._peek(world)
        view = w.view()
        shown = w.shown_at(compute=exact, newest=newest)
        reports = None if shown is None else shown[1]
        used = None if shown is None or reports is None else reports[shown[2]]
        tried = None if reports is None else reports.get(True)
        return WorldSummary(
            world=world,
            version=w.version,
            examples=w.examples,
            nodes=w.tree.n_nodes,
            leaves=w.tree.n_leaves,
            cv_accuracy=None if used is None else used.mean.accuracy,
            cv_accuracy_pruned=None if tried is None else tried.mean.accuracy,
            inhibited=sum(1 for r in view.rules if r.inhibited),
            over_general=sum(1 for r in view.rules if r.over_general),
            pruned=view.pruned,
            content_hash=self.content_hash(world),
            # null with the accuracies: fewer examples than folds computes none
            cv_version=None if shown is None or used is None else shown[0],
        )

    def cv_version(self, world: int) -> int | None:
        """The version whose CV figures a read that runs none shows (``newest``): the world's
        version, an earlier one, or None (none computed). Unlike ``WorldSummary.cv_version``
        it is given for a version of fewer examples than folds too (its figures: none, "n/a"),
        which the rules' ETag tells apart from this version's."""
        shown = self._peek(world).shown_at(compute=False, newest=True)
        return None if shown is None else shown[0]

    def summaries(self, exact: bool = True, newest: bool = False) -> list[WorldSummary]:
        """``summary`` of every world w0..w4."""
        return [self.summary(w, exact, newest) for w in WORLDS]

    # -- prune state (§7.9) ------------------------------------------------------------------
    def set_prune_states(self, world: int, states: Iterable[PruneState]) -> None:
        """Take ``states`` as the prune decisions of ``world`` (the service: its recorded
        ``prune_decisions``); each applies from its ``version`` on, and the world's tree is used
        as the newest one at or below its version says (``pruning`` module docstring)."""
        check_world(world)
        self._world(world).set_prune_states(states)

    def add_prune_state(self, world: int, state: PruneState) -> None:
        """Add one prune decision to ``world`` (replacing one of the same ``version``)."""
        check_world(world)
        self._world(world).add_prune_state(state)

    def prune_states(self, world: int) -> tuple[PruneState, ...]:
        """The world's prune decisions, by version."""
        return self._peek(world).prune_states

    def prune_state(self, world: int, version: int | None = None) -> PruneState | None:
        """The prune decision in effect at ``version`` (default: the world's current one)."""
        return self._peek(world).prune_state(version)

    def pruned(self, world: int) -> bool:
        """Whether ``decide`` and the reads use the world's tree pruned now."""
        return self._peek(world).pruned_in_use()

    def prune_due(self, world: int) -> bool:
        """Whether the world is due a new prune decision (``pruning.checkpoint_due``)."""
        return self._peek(world).prune_due()

    def prune_job(self, world: int) -> PruneJob | None:
        """The CV a prune decision of the world's current examples needs (None at or below the
        threshold), to run apart (``job.cv_job().run()``); ``decide_pruning(job.examples,
        config, reports)`` is then the policy's decision."""
        return self._peek(world).prune_job()

    def apply_prune_policy(self, world: int) -> PruneState | None:
        """In-process convenience: cross-validate the world's current examples now and record
        the policy's decision as in effect from its current version (None at or below the
        threshold: nothing to decide). The service does this apart from its locks instead,
        recording the decision from the world's next version."""
        w = self._peek(world)
        if not needs_cv(w.tree, self.config):
            return None
        reports = w.policy_reports()
        decision = decide_pruning(w.examples, self.config, reports)
        state = PruneState(w.version, decision.pruned, w.version, w.examples)
        self.add_prune_state(world, state)
        return state

    # -- serialization ---------------------------------------------------------------------
    def world_to_json(self, world: int) -> dict[str, Any]:
        """Snapshot of one world (tree, version, rule records)."""
        return self._peek(world).to_json()

    def load_world(self, world: int, d: dict[str, Any]) -> None:
        """Replace one world's state by a ``world_to_json`` snapshot."""
        check_world(world)
        self._world(world).load(d)

    def content_hash(self, world: int) -> str:
        """sha256 of ``world_to_json(world)`` (cached per version of the world)."""
        return self._peek(world).content_hash()

    def to_json(self) -> dict[str, Any]:
        """The whole knowledge base, canonically: config, every used world's snapshot document
        and, apart from them, its prune decisions (``serialize`` module docstring; per-robot
        oscillation state excluded)."""
        worlds = sorted(self._worlds)
        return {
            "format": KB_FORMAT,
            "format_version": KB_FORMAT_VERSION,
            "name": self.name,
            "config": self.config.to_json(),
            "worlds": {str(k): self._worlds[k].to_json() for k in worlds},
            "prune_states": {
                str(k): prune_states_to_json(self._worlds[k].prune_states)
                for k in worlds
                if self._worlds[k].prune_states
            },
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> KnowledgeBase:
        """Inverse of ``to_json``: the knowledge base decides, reads and is due prune decisions
        as the one written. A format-version-1 document (no prune states) loads with none
        recorded. ValueError naming the field on a malformed document."""
        check_kb_document(d)
        states = prune_states_from_json(d)
        kb = cls(KBConfig.from_stored(d["config"]), name=d["name"])
        for key, doc in d["worlds"].items():
            kb.load_world(int(key), doc)
        for world, held in states.items():
            kb.set_prune_states(world, held)
        return kb


class HistoryError(ValueError):
    """An item of a history that ``KnowledgeBase.rebuild_world`` cannot apply; ``index`` is its
    position in the history."""

    def __init__(self, index: int, message: str) -> None:
        super().__init__(message)
        self.index = index


_EMPTY_RECORD = RuleRecord()
_MISSING = object()
_CRISP_MEMO_SIZE = 4096
_SEARCH_ORDERS = {w: search_order(w) for w in WORLDS}
_WALL_MASKS: dict[str | None, int] = {None: 0, "LE": 1, "RI": 2}
