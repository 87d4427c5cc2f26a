"""Augmentation (§4.9): flagging over-general rules so that exploration specialises them.

A rule is over-general when it has been useful in some cases and harmful in others — at least
``over_general_min_each`` of each, and useful in at most ``over_general_max_useful_share`` of
them (a rule useful 964 times and harmful 6 times is a good rule with some noise, not an
over-general one) — without being inhibited, while its leaf still covers at most
``over_general_cover_factor`` x (useful + harmful) examples. Percepts reaching such a rule
get ``explore``; the explored experiences land in its leaf, and either split it (new paths,
new rule ids, fresh records) or outgrow the cover bound, which lifts the flag. The test is a
function of counts only, so it does not depend on the order of the experiences.
"""

from __future__ import annotations

from service.core.knowledge.config import KBConfig
from service.core.knowledge.inhibition import RuleRecord, is_inhibited


def is_over_general(record: RuleRecord | None, cover: int, config: KBConfig) -> bool:
    """The over-generality test of the module docstring.

    >>> c = KBConfig(over_general_min_each=3, over_general_cover_factor=2.0)
    >>> is_over_general(RuleRecord(3, 3), 10, c), is_over_general(RuleRecord(3, 3), 13, c)
    (True, False)
    >>> is_over_general(RuleRecord(5, 2), 3, c)
    False
    >>> is_over_general(RuleRecord(964, 6), 1210, KBConfig())
    False
    """
    if record is None or is_inhibited(record, config):
        return False
    k = config.over_general_min_each
    if record.useful < k or record.harmful < k:
        return False
    if record.useful > config.over_general_max_useful_share * record.evidence:
        return False
    return cover <= config.over_general_cover_factor * record.evidence
