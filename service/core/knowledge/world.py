"""One world of the hierarchy: its tree, version, rule records and derived views (§3.8).

A world's state is a pure function of its own learning events: the tree is ITI's (a function
of the example multiset), the records are commutative counts. The prune state the tree is used
in is an explicit input (``set_prune_states``, ``pruning.PruneState``), not derived. Everything
else — the rules, their marks, the compiled decision structure, the CV reports shown — is
derived from those lazily and cached until the next event.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterable
from dataclasses import dataclass, replace
from operator import attrgetter, itemgetter
from typing import Any

from service.core.iti import Attribute, CVReport, ITITree, MetricName, Node, fold_reports
from service.core.iti.attributes import row_sort_key
from service.core.knowledge.augmentation import is_over_general
from service.core.knowledge.config import KBConfig
from service.core.knowledge.encoding import FeatureSpace
from service.core.knowledge.inference import FiringTable
from service.core.knowledge.inhibition import RuleRecord, is_inhibited
from service.core.knowledge.pruning import PruneState, due_after, needs_cv
from service.core.knowledge.view_walk import LeafPiece, ViewWalker, Walk
from service.core.rules import RuleView, failure_label

_NODE, _PIECE = itemgetter(0), itemgetter(1)
_ID, _INHIBITED, _OVER_GENERAL = (
    attrgetter("id"),
    attrgetter("inhibited"),
    attrgetter("over_general"),
)
_TEXT, _FREQUENCIES = attrgetter("text"), attrgetter("frequencies")
_CLASS_INDICES = attrgetter("class_indices")

WORLD_FORMAT = "fdt-world"
WORLD_FORMAT_VERSION = 1


@dataclass(frozen=True)
class WorldView:
    """Everything derived from one version of a world."""

    rules: tuple[RuleView, ...]
    by_id: dict[str, RuleView]
    leaf_rule: dict[int, int]
    pruned: bool
    texts: tuple[str, ...]
    class_index: dict[str, int]
    frequencies: tuple[dict[str, float], ...]
    inhibited: tuple[bool, ...]
    over_general: tuple[bool, ...]
    class_indices: tuple[tuple[int, ...], ...]
    firing: FiringTable
    rule_ids: tuple[str, ...]
    class_weights: tuple[tuple[float, ...], ...] | None = None
    """Per rule, the weight of each of its classes (aligned with ``class_indices``) when the
    knowledge base weights consequents by frequency; None: every class at full strength."""


@dataclass(frozen=True)
class CVJob:
    """The inputs of one world version's cross-validation (``World.cv_job``): copies, so
    ``run`` needs nothing of the world."""

    version: int
    attributes: tuple[Attribute, ...]
    examples: list[tuple[dict[str, Any], str]]
    folds: int
    seed: int
    metric: MetricName
    views: tuple[bool, ...]

    def run(self) -> dict[bool, CVReport]:
        """``fold_reports`` of the examples for the views (False: unpruned, True: pruned)."""
        return fold_reports(
            self.attributes, self.examples, self.folds, self.seed, self.metric, self.views
        )


@dataclass(frozen=True)
class PruneJob:
    """The inputs of one prune decision's cross-validation (``World.prune_job``): the example
    multiset copied as it is held (a millisecond at 3,700 examples, under the caller's lock),
    ordered canonically by ``cv_job`` apart from the world (ordering them costs 30 times
    more)."""

    version: int
    attributes: tuple[Attribute, ...]
    rows: dict[tuple[tuple[Any, ...], str], int]
    folds: int
    seed: int
    metric: MetricName

    @property
    def examples(self) -> int:
        return sum(self.rows.values())

    def cv_job(self) -> CVJob:
        """The ``CVJob`` of both views over the examples in canonical order (as
        ``ITITree.examples``)."""
        names = [a.name for a in self.attributes]
        examples: list[tuple[dict[str, Any], str]] = []
        ordered = sorted(self.rows.items(), key=lambda e: (row_sort_key(e[0][0]), e[0][1]))
        for (row, label), k in ordered:
            examples.extend((dict(zip(names, row, strict=True)), label) for _ in range(k))
        return CVJob(
            self.version,
            self.attributes,
            examples,
            self.folds,
            self.seed,
            self.metric,
            (False, True),
        )


class World:
    """The tree and rule records of one world."""

    def __init__(self, number: int, space: FeatureSpace, config: KBConfig) -> None:
        self.number = number
        self.space = space
        self.config = config
        self.features = space.feature_names(number)
        self.tree = ITITree(space.attributes(number), config.metric)
        self.version = 0
        self.records: dict[str, RuleRecord] = {}
        self._view: WorldView | None = None
        self._decision_view: WorldView | None = None
        # the last view's walk (its shadow: per-leaf pieces by path), and the last view built
        # with the walk's leaves, reused by the next view (an event changes few leaves)
        self._walker = ViewWalker(
            number, self.features, {f: space.domain(f) for f in self.features}, space.classes
        )
        self._last: tuple[list[tuple[Node, LeafPiece]], WorldView] | None = None
        # the records as the last walk saw them (a shallow copy): which changed since
        self._records_seen: dict[str, RuleRecord] | None = None
        self._view_key: tuple[int, bool] = (-1, False)
        self._prune_states: list[PruneState] = []
        self._prune_versions: list[int] = []
        # the CV reports shown for a version (None: too few examples), once computed
        self._shown: dict[bool, CVReport] | None = None
        self._shown_version = -1
        # the newest CV figures computed for any version, with the version and whether the tree
        # was used pruned at it: what a read that runs no CV shows when this version's are not
        # computed yet (a learn moved the world on while its CV ran apart)
        self._newest: tuple[int, dict[bool, CVReport] | None, bool] | None = None
        self._hash: str | None = None
        # the last CV reports and the examples they were made from: an event that leaves the
        # example multiset unchanged (a useless experience, rule evidence) reuses them
        self._cv_cache: tuple[list[tuple[dict[str, Any], str]], dict[bool, CVReport]] | None = None

    # -- events ----------------------------------------------------------------------------
    def touch(self) -> None:
        """One learning event happened: bump the version, drop the derived views."""
        self.version += 1
        self.drop_views()

    def drop_views(self) -> None:
        """Forget the derived views of this version (they map leaves by node identity, and a
        tree restructured back to the same content has new nodes)."""
        self._view = None
        self._hash = None
        self._decision_view = None

    @property
    def examples(self) -> int:
        return self.tree.size

    # -- prune state -----------------------------------------------------------------------
    def set_prune_states(self, states: Iterable[PruneState]) -> None:
        """Take ``states`` as the world's prune decisions (one per version: a later one in
        ``states`` replaces an earlier one of the same version)."""
        by_version = {s.version: s for s in states}
        self._prune_states = [by_version[v] for v in sorted(by_version)]
        self._prune_versions = sorted(by_version)
        self._view = None
        self._decision_view = None

    def add_prune_state(self, state: PruneState) -> None:
        """Add (or replace, same version) one prune decision; one already held changes
        nothing (the views are kept)."""
        i = bisect_right(self._prune_versions, state.version)
        if i and self._prune_states[i - 1] == state:
            return
        self.set_prune_states([*self._prune_states, state])

    @property
    def prune_states(self) -> tuple[PruneState, ...]:
        return tuple(self._prune_states)

    def prune_state(self, version: int | None = None) -> PruneState | None:
        """The prune decision in effect at ``version`` (default: the world's): the newest one
        at or below it."""
        at = self.version if version is None else version
        i = bisect_right(self._prune_versions, at)
        return self._prune_states[i - 1] if i else None

    def pruned_in_use(self) -> bool:
        """Whether decisions and reads use the tree pruned: above the threshold, as the
        decision in effect says (no decision: unpruned)."""
        if not needs_cv(self.tree, self.config):
            return False
        state = self.prune_state()
        return state is not None and state.pruned is True

    def prune_due(self) -> bool:
        """Whether a new prune decision is due (``pruning.checkpoint_due``) against the newest
        decision recorded; never while that one takes effect at a later version only.

        A decision is recorded from the world's next version on, and at most one waits so (the
        service records none while one waits: it would take effect at the same version). Due
        meanwhile, a world got a CV that could not be recorded, then another and another until
        its next event: a CV that started at 400 examples and ended after a /learn to 800 left
        the world at 800 re-running its 800-example CV for good."""
        newest = self._prune_states[-1] if self._prune_states else None
        if newest is not None and newest.version > self.version:
            return False
        return due_after(newest, self.tree.size, self.config)

    def policy_reports(self) -> dict[bool, CVReport]:
        """Both views' CV reports of the current examples (reused while they are the ones the
        kept reports were made from), for the policy (``decide_pruning``)."""
        return self._reports((False, True))

    def prune_job(self) -> PruneJob | None:
        """The cross-validation a prune decision of this version needs (both views), as a job
        that runs apart from the world (``PruneJob.cv_job().run()``); None at or below the
        threshold."""
        if not needs_cv(self.tree, self.config):
            return None
        c = self.config
        rows = self.tree.root.gather_rows()
        return PruneJob(
            self.version, tuple(self.tree.attributes), rows, c.cv_folds, c.seed, c.metric
        )

    # -- derived views ---------------------------------------------------------------------
    def view(self) -> WorldView:
        """Rules with marks and the firing tree of this version, in the prune state in use
        (``pruned_in_use``); no CV."""
        pruned = self.pruned_in_use()
        key = (self.version, pruned)
        if self.tree.pruned != pruned:
            if pruned:
                self.tree.prune()
            else:
                self.tree.unprune()
        if self._view is None or self._view_key != key:
            self._view = self._build_view(pruned)
            self._view_key = key
            self._decision_view = None
        return self._view

    def decision_view(self) -> WorldView:
        """``view()``, kept until the next event or prune state (the decide hot path)."""
        view = self._decision_view
        if view is None:
            view = self._decision_view = self.view()
        return view

    def _build_view(self, pruned: bool) -> WorldView:
        """The view of the tree as it reads now: the leaves' pieces and the firing tree from
        the incremental walk (``view_walk``; a subtree taken whole takes its firing subtree
        while no rule's inhibition changed), the rest from the last view: with as many leaves,
        only the leaves the walk did not take from it and the rules of changed records are
        looked at (``_updated_view``); else rules are reused from it where their number,
        classes and record are the same."""
        records, config, seen = self.records, self.config, self._records_seen or {}
        changed = self._changed_records()
        marks_kept = changed is not None and all(
            is_inhibited(seen.get(rid), config) == is_inhibited(records.get(rid), config)
            for rid in changed
        )
        walk = self._walker.walk(
            self.tree.root,
            pruned,
            lambda piece: is_inhibited(records.get(piece.path.rule_id), config),
            marks_kept,
        )
        self._records_seen = dict(records)
        last = self._last
        if last is not None and changed is not None and len(last[0]) == len(walk.leaves):
            view = self._updated_view(last[0], last[1], walk, changed, pruned)
        else:
            view = self._new_view(walk, pruned, {} if last is None else last[1].by_id)
        self._last = (walk.leaves, view)
        return view

    def _new_view(self, walk: Walk, pruned: bool, rules: dict[str, RuleView]) -> WorldView:
        """The view of ``walk``, every rule looked at (``rules``: the last view's, by id)."""
        leaves = walk.leaves
        pieces = list(map(_PIECE, leaves))
        marked = [
            self._rule(number, piece, rules.get(piece.path.rule_id))
            for number, piece in enumerate(pieces, start=1)
        ]
        rule_ids = tuple(map(_ID, marked))
        return WorldView(
            tuple(marked),
            dict(zip(rule_ids, marked, strict=True)),
            dict(zip(map(id, map(_NODE, leaves)), range(len(leaves)), strict=True)),
            pruned,
            tuple(map(_TEXT, pieces)),
            self._walker.class_index,
            tuple(map(_FREQUENCIES, pieces)),
            tuple(map(_INHIBITED, marked)),
            tuple(map(_OVER_GENERAL, marked)),
            tuple(map(_CLASS_INDICES, pieces)),
            FiringTable.of(walk.firing),
            rule_ids,
            tuple(map(self._weights, pieces)) if self.config.consequents == "frequency" else None,
        )

    def _updated_view(
        self,
        previous: list[tuple[Node, LeafPiece]],
        last: WorldView,
        walk: Walk,
        changed: set[str],
        pruned: bool,
    ) -> WorldView:
        """The view of ``walk`` as ``last`` (the view of the walk of leaves ``previous``, as
        many) with the leaves at the indices where the walk's leaf is not the last one's, and
        the rules of the records ``changed`` since, looked at again."""
        leaves = walk.leaves
        redo = {k for k, (a, b) in enumerate(zip(previous, leaves, strict=True)) if a is not b}
        for rid in changed:
            rule = last.by_id.get(rid)
            if rule is not None:
                redo.add(rule.number - 1)
        if not redo:
            return replace(last, pruned=pruned, firing=FiringTable.of(walk.firing))
        marked, rule_ids, texts = list(last.rules), list(last.rule_ids), list(last.texts)
        frequencies, class_indices = list(last.frequencies), list(last.class_indices)
        inhibited, over_general = list(last.inhibited), list(last.over_general)
        weights = None if last.class_weights is None else list(last.class_weights)
        by_id, leaf_rule = dict(last.by_id), dict(last.leaf_rule)
        for k in redo:  # (all out first: a rule or node may move between these indices)
            del by_id[rule_ids[k]], leaf_rule[id(previous[k][0])]
        for k in redo:
            node, piece = leaves[k]
            rule = self._rule(k + 1, piece, last.by_id.get(piece.path.rule_id))
            marked[k], rule_ids[k], texts[k] = rule, rule.id, piece.text
            frequencies[k], class_indices[k] = piece.frequencies, piece.class_indices
            inhibited[k], over_general[k] = rule.inhibited, rule.over_general
            if weights is not None:
                weights[k] = self._weights(piece)
            by_id[rule.id], leaf_rule[id(node)] = rule, k
        return WorldView(
            tuple(marked),
            by_id,
            leaf_rule,
            pruned,
            tuple(texts),
            last.class_index,
            tuple(frequencies),
            tuple(inhibited),
            tuple(over_general),
            tuple(class_indices),
            FiringTable.of(walk.firing),
            tuple(rule_ids),
            None if weights is None else tuple(weights),
        )

    @staticmethod
    def _weights(piece: LeafPiece) -> tuple[float, ...]:
        """The consequent weights of a leaf with ``consequents="frequency"``."""
        return tuple(relative_frequencies(piece.classes).values())

    def _changed_records(self) -> set[str] | None:
        """The rule ids whose records changed since the last walk (a changed record is a new
        object: records are values); None when there was no walk."""
        seen, records = self._records_seen, self.records
        if seen is None:
            return None
        if seen == records:  # compares the unchanged records by identity
            return set()
        return {
            rid for rid in seen.keys() | records.keys() if seen.get(rid) is not records.get(rid)
        }

    def _rule(self, number: int, piece: LeafPiece, previous: RuleView | None) -> RuleView:
        """Rule ``number`` of the leaf ``piece``, with its record's marks: ``previous`` (the
        last view's rule of that id) when nothing it shows changed."""
        path = piece.path
        record = self.records.get(path.rule_id)
        useful, harmful = (record.useful, record.harmful) if record else (0, 0)
        if (
            previous is not None
            and previous.number == number
            and previous.classes is piece.classes
            and previous.useful == useful
            and previous.harmful == harmful
        ):
            return previous
        return RuleView(
            id=path.rule_id,
            world=self.number,
            number=number,
            conditions=path.conditions,
            classes=piece.classes,
            cover=piece.n,
            inhibited=is_inhibited(record, self.config),
            over_general=is_over_general(record, piece.n, self.config),
            useful=useful,
            harmful=harmful,
            failed={} if piece.failed is None else piece.failed,
        )

    def _shown_views(self) -> tuple[bool, ...] | None:
        """The views whose CV reports the reads show: both above the threshold (the tree as
        used, and the pruned tree's accuracy), the unpruned one below; None with fewer examples
        than folds."""
        if self.tree.size < self.config.cv_folds:
            return None
        return (False, True) if needs_cv(self.tree, self.config) else (False,)

    def shown_reports(self, compute: bool = True) -> dict[bool, CVReport] | None:
        """The CV reports of this version's examples the reads show (``_shown_views``); None
        with too few examples, or, with ``compute=False``, when they would need a CV not run
        for this version yet. Nothing the world decides depends on them."""
        if self._shown_version == self.version:
            return self._shown
        views = self._shown_views()
        if views is None:
            reports = None
        elif not compute:
            return None
        else:
            reports = self._reports(views)
        self._show(reports)
        return reports

    def _show(self, reports: dict[bool, CVReport] | None) -> None:
        """Take ``reports`` as this version's shown CV reports (and the newest computed)."""
        self._shown, self._shown_version = reports, self.version
        self._newest = (self.version, reports, self.pruned_in_use())

    def shown_at(
        self, compute: bool = True, newest: bool = False
    ) -> tuple[int, dict[bool, CVReport] | None, bool] | None:
        """The CV reports the reads show, as ``(version, reports, pruned)``: the version they
        were computed for, the reports (None: too few examples) and whether the tree was used
        pruned at that version. This version's (``shown_reports``); with ``compute=False`` and
        ``newest``, when this version's are not computed, the newest computed for an earlier
        version; None when there are none."""
        reports = self.shown_reports(compute)
        if self._shown_version == self.version:
            return self.version, reports, self.pruned_in_use()
        return self._newest if newest else None

    def cv_report(self, compute: bool = True) -> CVReport | None:
        """The n-fold CV report of the tree as it is used (pruned or not); None when there
        are fewer examples than folds (or, with ``compute=False``, when it would need a CV
        that has not been run for this version)."""
        reports = self.shown_reports(compute)
        if reports is None:
            return None
        return reports[self.pruned_in_use()]

    def cv_job(self, report: bool = True) -> CVJob | None:
        """The cross-validation that reading this version's CV accuracies would run
        (``shown_reports``), as a job that runs apart from the world (``CVJob.run``); None when
        no CV would run (too few examples, reports already at hand, or ``report=False``: a read
        that shows no CV accuracy needs none, the prune state being an input).

        A CV of a large world takes seconds: a caller that holds a lock around reads can run
        the job without it and hand the reports back with ``accept_cv``."""
        if not report or self._shown_version == self.version:
            return None
        views = self._shown_views()
        if views is None:
            return None
        examples = self.tree.examples()
        cached = self._cached_reports(views, examples)
        if cached is not None:  # the example multiset did not change: shown without a CV
            self._show({v: cached[v] for v in views})
            return None
        c = self.config
        attributes = tuple(self.tree.attributes)
        return CVJob(self.version, attributes, examples, c.cv_folds, c.seed, c.metric, views)

    def accept_cv(self, job: CVJob, reports: dict[bool, CVReport]) -> None:
        """Keep the reports of ``job`` (run apart) for this version's reads; a job of an
        earlier version is not kept for this version, only as the newest figures computed
        (``shown_at``) when none later are."""
        if job.version != self.version:
            if job.version < self.version and (
                self._newest is None or self._newest[0] < job.version
            ):
                state = self.prune_state(job.version)
                pruned = True in job.views and state is not None and state.pruned is True
                shown = {v: reports[v] for v in job.views if v in reports}
                if pruned in shown:
                    self._newest = (job.version, shown, pruned)
            return
        self._cv_cache = (job.examples, reports)
        views = self._shown_views()
        if views is not None and all(v in reports for v in views):
            self._show({v: reports[v] for v in views})

    def _cached_reports(
        self, views: tuple[bool, ...], examples: list[tuple[dict[str, Any], str]]
    ) -> dict[bool, CVReport] | None:
        """The kept CV reports when they cover ``views`` and were made from ``examples``."""
        cached = self._cv_cache
        if cached is not None and all(v in cached[1] for v in views) and cached[0] == examples:
            return cached[1]
        return None

    def _reports(self, views: tuple[bool, ...]) -> dict[bool, CVReport]:
        """CV reports of the current examples for ``views`` (False: unpruned, True: pruned),
        reused while the example multiset is the one they were made from."""
        examples = self.tree.examples()
        cached = self._cached_reports(views, examples)
        if cached is not None:
            return cached
        c = self.config
        reports = fold_reports(self.tree.attributes, examples, c.cv_folds, c.seed, c.metric, views)
        self._cv_cache = (examples, reports)
        return reports

    # -- serialization ---------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """Canonical document: the tree (full, unpruned view: the prune state is an input
        kept apart, not stored), the version and the non-empty rule records."""
        was_pruned = self.tree.pruned
        if was_pruned:
            self.tree.unprune()
        tree = self.tree.to_json()
        if was_pruned:
            self.tree.prune()
        return {
            "format": WORLD_FORMAT,
            "format_version": WORLD_FORMAT_VERSION,
            "world": self.number,
            "version": self.version,
            "tree": tree,
            "records": {
                rid: [r.useful, r.harmful]
                for rid, r in sorted(self.records.items())
                if r.useful or r.harmful
            },
        }

    def content_hash(self) -> str:
        """sha256 of the canonical ``to_json`` document, computed once per version."""
        if self._hash is None:
            from service.core.iti.serialize import content_hash

            self._hash = content_hash(self.to_json())
        return self._hash

    def load(self, d: dict[str, Any]) -> None:
        """Replace this world's state by a document of ``to_json``."""
        if not isinstance(d, dict) or d.get("format") != WORLD_FORMAT:
            raise ValueError(f"world document must have format {WORLD_FORMAT!r}")
        if d.get("format_version") != WORLD_FORMAT_VERSION:
            raise ValueError(f"world document format_version must be {WORLD_FORMAT_VERSION}")
        if d.get("world") != self.number:
            raise ValueError(f"world document is for world {d.get('world')!r}, not {self.number}")
        version = d.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 0:
            raise ValueError("world document version must be an integer >= 0")
        tree = ITITree.from_json(d.get("tree"))  # type: ignore[arg-type]
        if tuple(tree.attributes) != tuple(self.tree.attributes):
            raise ValueError(f"world document tree has the wrong features for w{self.number}")
        if tree.metric != self.config.metric:
            raise ValueError(
                f"world document tree uses metric {tree.metric!r}, not {self.config.metric!r}"
            )
        self._check_examples(tree)
        records_doc = d.get("records", {})
        if not isinstance(records_doc, dict):
            raise ValueError("world document records must be an object")
        records: dict[str, RuleRecord] = {}
        for rid, pair in records_doc.items():
            if (
                not isinstance(rid, str)
                or not rid.startswith(f"w{self.number}:")
                or not isinstance(pair, list)
                or len(pair) != 2
                or any(isinstance(x, bool) or not isinstance(x, int) or x < 0 for x in pair)
            ):
                raise ValueError(f"world document record {rid!r} must be [useful, harmful] >= 0")
            records[rid] = RuleRecord(pair[0], pair[1])
        self.replace(tree, records, version)

    def _check_examples(self, tree: ITITree) -> None:
        """ValueError naming the feature or label when a loaded tree holds an example this
        knowledge base cannot have learned: a value outside its feature's domain (a fuzzy w0
        document, ``GRL`` terms, in a crisp knowledge base, whose ``GRL`` is a sector) or a
        label that is no class (in w4 also a class's failure label, ``w4_failures``). Such a
        tree loaded, and every decide or read of the world then failed with a KeyError."""
        domains = [frozenset(self.space.domain(f)) for f in self.features]
        labels = set(self.space.classes)
        if self.number == 4:
            labels |= {failure_label(c) for c in self.space.classes}
        for row, label in tree.root.gather_rows():
            for feature, domain, value in zip(self.features, domains, row, strict=True):
                if value not in domain:
                    raise ValueError(
                        f"world document tree: {value!r} is not a value of {feature} in "
                        f"w{self.number} of this knowledge base "
                        f"({', '.join(self.space.domain(feature))})"
                    )
            if label not in labels:
                raise ValueError(
                    f"world document tree: label {label!r} is not a class of w{self.number} "
                    f"of this knowledge base ({', '.join(self.space.classes)})"
                )

    def replace(self, tree: ITITree, records: dict[str, RuleRecord], version: int) -> None:
        """Take ``tree`` (unpruned), ``records`` and ``version`` as this world's state (its prune
        decisions are kept: they are set apart)."""
        tree.unprune()
        self.tree = tree
        self.records = records
        self.version = version
        self._view = None
        self._hash = None
        self._decision_view = None
        self._walker.forget()
        self._records_seen = None
        self._last = None
        self._shown_version = -1
        self._newest = None


def relative_frequencies(classes: dict[str, int]) -> dict[str, float]:
    """Each class's count over the leaf's largest count (the most frequent class weighs 1):
    the consequent weights of ``consequents="frequency"``.

    >>> relative_frequencies({"TLE": 30, "TRI": 10})
    {'TLE': 1.0, 'TRI': 0.3333333333333333}
    """
    top = max(classes.values())
    return {c: k / top for c, k in classes.items()}
