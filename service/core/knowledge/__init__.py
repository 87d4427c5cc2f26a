"""The navigation knowledge base: one fuzzy decision tree per world (chapters 4, 5, 7).

Public names follow docs/architecture.md §3.
"""

from service.core.knowledge.base import HistoryError, KnowledgeBase
from service.core.knowledge.config import KBConfig
from service.core.knowledge.pruning import PruneState
from service.core.knowledge.types import (
    WORLDS,
    Decision,
    Experience,
    FiredRule,
    LearnResult,
    WorldSummary,
)
from service.core.rules import RuleView

__all__ = [
    "WORLDS",
    "Decision",
    "Experience",
    "FiredRule",
    "HistoryError",
    "KBConfig",
    "KnowledgeBase",
    "LearnResult",
    "PruneState",
    "RuleView",
    "WorldSummary",
]
