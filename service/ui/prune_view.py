"""What the audit page says about a world's prune state (§7.9, docs/knowledge.md "Prune /
un-prune").

The state a world's tree is used in comes from the recorded prune decisions (the store's
``prune_decisions`` rows, which every process holds in memory with its events:
``KnowledgeBase.prune_states``). A decision recorded at world version N takes effect at N, i.e.
at the learning event after the one it was decided on; until then the world keeps its previous
state. So the page shows the state in effect at the version it shows *and* the next recorded
one, never inferring "not kept" from the state in use alone (a decision to prune may be
recorded and not in effect yet, or none made yet while its CV runs).

>>> s = PruneState(81, True, 80, 80)
>>> describe(s)
'pruned, by a CV of 80 examples at version 80'
>>> describe(PruneState(90, None))
'no decision (a rollback restored a version that had none)'
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

from service.core.knowledge import PruneState


def describe(state: PruneState) -> str:
    """One recorded state in words: what it decided and on what."""
    if state.pruned is None:
        if state.decided_on_version is None:
            return "no decision (a rollback restored a version that had none)"
        return "no decision"
    what = "pruned" if state.pruned else "unpruned (the pruned tree was not kept)"
    if state.decided_on_version is None or state.examples is None:
        return what
    return f"{what}, by a CV of {state.examples} examples at version {state.decided_on_version}"


def used_pruned(state: PruneState | None) -> bool:
    """Whether a state has the tree used pruned (above the threshold; none: unpruned)."""
    return state is not None and state.pruned is True


@dataclass(frozen=True)
class PruneView:
    """A world's prune state as seen at one version (``version``)."""

    version: int
    current: bool
    """Whether ``version`` is the world's current version."""
    examples: int
    threshold: int
    required_accuracy: float
    pruned: bool
    """Whether the tree is used pruned at ``version`` (``WorldSummary.pruned``)."""
    in_effect: PruneState | None
    """The recorded state in effect at ``version`` (the newest at or below it)."""
    upcoming: PruneState | None
    """The first recorded state after ``version``: at the current version, one recorded and
    taking effect at the next learning event."""
    due: bool
    """At the current version: a new decision is due (its CV runs apart, then it is recorded
    and takes effect at the learning event after that)."""
    cv_accuracy_pruned: float | None
    """The pruned tree's CV accuracy of the examples at ``version`` (None: not computed)."""

    @property
    def above_threshold(self) -> bool:
        return self.examples > self.threshold

    @property
    def not_kept(self) -> bool:
        """Whether the newest decision seen here says the pruned tree is not kept."""
        newest = self.upcoming or self.in_effect
        return newest is not None and newest.pruned is False

    @property
    def changes(self) -> bool:
        """Whether the upcoming state changes whether the tree is used pruned."""
        return self.upcoming is not None and used_pruned(self.upcoming) != self.pruned


def prune_view(
    states: Sequence[PruneState],
    version: int,
    current: bool,
    examples: int,
    threshold: int,
    required_accuracy: float,
    pruned: bool,
    due: bool,
    cv_accuracy_pruned: float | None,
) -> PruneView:
    """The view of ``states`` (in version order) at ``version``."""
    i = bisect_right([s.version for s in states], version)
    return PruneView(
        version=version,
        current=current,
        examples=examples,
        threshold=threshold,
        required_accuracy=required_accuracy,
        pruned=pruned,
        in_effect=states[i - 1] if i else None,
        upcoming=states[i] if i < len(states) else None,
        due=due and current,
        cv_accuracy_pruned=cv_accuracy_pruned,
    )


@dataclass(frozen=True)
class PruneChange:
    """A recorded state taking effect at ``state.version`` (a history row's mark)."""

    state: PruneState
    before: PruneState | None
    """The state in effect just before it."""

    @property
    def switches(self) -> bool:
        """Whether it changes whether the tree is used pruned (given more examples than the
        threshold, which every decision was made above)."""
        return used_pruned(self.state) != used_pruned(self.before)

    def text(self) -> str:
        """What the history says at the version it takes effect at."""
        was = "pruned" if used_pruned(self.before) else "unpruned"
        if self.switches:
            now = "pruned" if used_pruned(self.state) else "unpruned"
            return (
                f"prune state changes: the tree is used {now} from this version on (was {was});"
                f" decision: {describe(self.state)}"
            )
        return f"prune decision takes effect: {describe(self.state)}; the tree stays {was}"


def changes_by_version(states: Sequence[PruneState]) -> dict[int, PruneChange]:
    """Each recorded state by the version it takes effect at, with the one before it; but not
    a rollback's "no decision" where none was in effect either (it changes nothing: every
    rollback of a world that never had a decision read "prune decision takes effect: no
    decision", in its history row and in its diff).

    >>> sorted(changes_by_version([PruneState(5, None), PruneState(9, True, 8, 80)]))
    [9]
    >>> sorted(changes_by_version([PruneState(9, True, 8, 80), PruneState(12, None)]))
    [9, 12]
    """
    out: dict[int, PruneChange] = {}
    before: PruneState | None = None
    for s in states:
        if s.pruned is None and (before is None or before.pruned is None):
            continue
        out[s.version] = PruneChange(s, before)
        before = s
    return out


def between(states: Sequence[PruneState], v_from: int, v_to: int) -> list[PruneChange]:
    """The recorded states taking effect in ``(min, max]`` of the two versions (a diff)."""
    lo, hi = sorted((v_from, v_to))
    changes = changes_by_version(states)
    return [c for v, c in sorted(changes.items()) if lo < v <= hi]
