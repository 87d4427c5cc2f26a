"""Table 7.3: cross-validated accuracy per world before and after pruning (§7.9, §7.9.1).

The service reports the CV accuracy of the tree it serves. The training knowledge bases keep
their trees unpruned (a prune threshold above any example count: the service cross-validates on
every tree rebuild once a world is above the threshold, too slow for step-by-step training), so
their accuracy is the *before pruning* column. For the *after pruning* column the experiences
that grew the training trees are replayed into a fresh knowledge base with the thesis's
threshold (about 200 examples, §4.8.4), where the service's prune / un-prune policy decides once
per world.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Protocol

from clients.models import Experience, LearnResult, WorldsOverview
from sim_client.training.results import WorldStat
from sim_client.training.trainer import world_stats

NAVIGATION_CONFIG = {
    "learn_policy": "new",
    "consequents": "frequency",
    "output_policy": "largest_mode",
    "near_miss_reading": 900,
}
"""The demo's knowledge-base options beyond the thesis's defaults (docs/knowledge.md, docs/demo.md
§7): learn only new knowledge (§5.6 step 6), frequency-weighted consequents, one output mode, no
credit for near misses."""
UNPRUNED_CONFIG = {**NAVIGATION_CONFIG, "prune_threshold": 1_000_000}
"""Training knowledge bases: never pruned while they learn (see the module docstring)."""
PRUNED_CONFIG = {**NAVIGATION_CONFIG, "learn_policy": "all", "prune_threshold": 200}
"""The replay: the thesis's pruning threshold (§4.8.4, §7.9). Only the experiences that grew the
training trees are replayed (the archive keeps those), and all of them must grow the replayed
trees too: without a decision id a followed decision cannot be told from an explored action."""


class ReplayService(Protocol):
    """What the replay needs from :class:`clients.FDTClient`."""

    def learn_many(self, experiences: Sequence[Experience]) -> list[LearnResult]: ...

    def worlds(self) -> WorldsOverview: ...


def replayable(experience: Experience) -> Experience:
    """The experience without the ids that belong to the original knowledge base."""
    return experience.model_copy(update={"idempotency_key": None, "decision_id": None})


def merge_pruning(unpruned: Sequence[WorldStat], pruned: Sequence[WorldStat]) -> list[WorldStat]:
    """The training worlds with both columns of Table 7.3 filled in.

    >>> a = [WorldStat(0, 300, 9, 5, 300, cv_accuracy=0.7)]
    >>> b = [WorldStat(0, 300, 5, 3, 300, cv_accuracy=0.72, pruned=True)]
    >>> w = merge_pruning(a, b)[0]
    >>> w.cv_accuracy_unpruned, w.cv_accuracy_pruned, w.pruned
    (0.7, 0.72, False)
    """
    after = {w.world: w for w in pruned}
    merged = []
    for w in unpruned:
        p = after.get(w.world)
        merged.append(
            dataclasses.replace(
                w,
                cv_accuracy_unpruned=w.cv_accuracy,
                cv_accuracy_pruned=p.cv_accuracy if p is not None and p.pruned else None,
            )
        )
    return merged


def pruned_worlds(service: ReplayService, experiences: Sequence[Experience]) -> list[WorldStat]:
    """Replay ``experiences`` into ``service``'s (fresh) knowledge base; its world rows."""
    if experiences:
        service.learn_many([replayable(e) for e in experiences])
    return world_stats(service.worlds())
