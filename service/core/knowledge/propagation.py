"""Propagation of knowledge down the hierarchy (§5.6 NavigationMode, §7.11).

When world x has no usable knowledge for a percept — no tree yet, no active path, or only
inhibited rules — the trees of the simpler worlds x-1 … w0 are searched in turn and the first
that decides is used; the decision says which (``knowledge_world``, ``propagated``). A lower
world's features are a subset of a higher world's (DESIGN §3.5), so any percept can be read
in any lower world's format. With no knowledge anywhere the answer is ``explore``.

w4 is the exception: wall following serves another aim than w0..w3's goal seeking, and it is
entered exactly when that goal seeking has trapped the robot (§7.12), so w4 borrows nothing --
without w4 knowledge the robot explores, and the explored steps are judged by w4's own
usefulness (``wall_following``).
"""

from __future__ import annotations


def search_order(world: int) -> tuple[int, ...]:
    """Worlds to consult for a percept of ``world``, its own first.

    >>> search_order(3), search_order(0), search_order(4)
    ((3, 2, 1, 0), (0,), (4,))
    """
    if not 0 <= world <= 4:
        raise ValueError(f"world must be one of 0, 1, 2, 3, 4, got {world!r}")
    if world == 4:
        return (4,)
    return tuple(range(world, -1, -1))
