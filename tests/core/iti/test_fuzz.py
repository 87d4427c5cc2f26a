"""A seeded random walk over ITI's operations (adds, duplicate adds, removes, drains to empty,
``from_json(to_json())`` reloads, pruned-view toggles, lazy reads), 1-25 classes: after every
operation the tree must be the batch tree of what it holds (pruned view included), as the
service reads it after every learn. Deterministic seeds (30 walks of 250 steps, about 15 s)."""

from __future__ import annotations

import math
import random
import zlib
from collections.abc import Callable
from typing import Any

import pytest

from service.core.iti import Attribute, ITITree

Example = tuple[dict[str, Any], str]


def make_space(rng: random.Random) -> tuple[list[Attribute], Callable[[], Example]]:
    """Attributes (1-7, symbolic, numeric or mixed), 1-25 labels and an example generator."""
    kind = rng.choice(["symbolic", "symbolic", "numeric", "mixed"])
    attributes = [
        Attribute(
            f"a{i}",
            "symbolic"
            if kind == "symbolic" or (kind == "mixed" and rng.random() < 0.5)
            else "numeric",
        )
        for i in range(rng.randint(1, 7))
    ]
    labels = [f"L{j:02d}" for j in range(rng.choice([1, 2, 2, 3, 5, 8, 13, 25]))]
    symbols = [[f"v{k}" for k in range(rng.randint(1, 6))] for _ in attributes]
    mode = rng.choice(["small", "adjacent", "wide", "ints"])
    if mode == "small":
        numbers = [0.0, 0.5, 1.0, 1.5, 2.0]
    elif mode == "adjacent":
        x = rng.choice([1.0, 0.1, 1e300, 5e-324, 3.0])
        numbers = [
            x,
            math.nextafter(x, math.inf),
            math.nextafter(math.nextafter(x, math.inf), math.inf),
        ]
        numbers += [-x, 0.0]
    elif mode == "wide":
        numbers = [-1.7e308, -1.0, 0.0, 1e-300, 1.0, 1.7e308, 2.5, 3.5]
    else:
        numbers = [float(k) for k in range(rng.randint(1, 12))]
    p_missing = rng.choice([0.0, 0.0, 0.05, 0.3])
    constant_first = rng.random() < 0.2
    noise = rng.choice([0.0, 0.1, 0.4, 1.0])

    def example() -> Example:
        row: dict[str, Any] = {}
        for i, a in enumerate(attributes):
            if rng.random() < p_missing:
                continue
            if constant_first and i == 0:
                row[a.name] = "k" if a.kind == "symbolic" else 1.0
            elif a.kind == "symbolic":
                row[a.name] = rng.choice(symbols[i])
            else:
                row[a.name] = rng.choice(numbers)
        h = zlib.crc32(repr(sorted(row.items())).encode()) % len(labels)  # a function of the row
        return row, labels[h] if rng.random() >= noise else rng.choice(labels)

    return attributes, example


def walk(
    seed: int,
    steps: int,
    metrics: tuple[str, ...] = ("ks", "info_gain", "gain_ratio"),
    removes: tuple[float, ...] = (0.0, 0.2, 0.45, 0.6),
) -> None:
    """``steps`` random operations (metric drawn from ``metrics``, remove probability from
    ``removes``), the tree compared with the batch tree after each."""
    rng = random.Random(seed)
    attributes, example = make_space(rng)
    metric = rng.choice(metrics)
    lazy = rng.random() < 0.3
    tree = ITITree(attributes, metric, lazy=lazy)  # type: ignore[arg-type]
    held: list[Example] = []
    seen: list[Example] = []
    p_remove = rng.choice(removes)
    p_duplicate = rng.choice([0.0, 0.3, 0.8])
    for step in range(steps):
        if held and rng.random() < p_remove:
            x, y = held.pop(rng.randrange(len(held)))
            tree.remove(x, y)
        else:
            if seen and rng.random() < p_duplicate:
                x, y = rng.choice(seen)
            else:
                x, y = example()
                seen.append((x, y))
            tree.add(x, y)
            held.append((x, y))
        op = rng.random()
        if op < 0.02:
            document = tree.to_json()
            tree = ITITree.from_json(document)
            assert tree.to_json() == document
        elif op < 0.04:
            (tree.unprune if tree.pruned else tree.prune)()
        elif op < 0.1 and lazy:
            tree.classify(example()[0])
        if rng.random() < 0.03:
            while held:
                tree.remove(*held.pop())
        if lazy and rng.random() < 0.7:
            continue  # leave the lazy tree unrestored for a while
        batch = ITITree.batch(attributes, held, metric)  # type: ignore[arg-type]
        if tree.pruned:
            batch.prune()
        where = f"seed {seed} step {step} ({metric}, lazy={lazy}, {len(held)} held)"
        assert tree.snapshot() == batch.snapshot(), where
        assert tree.content_hash() == batch.content_hash(), where


@pytest.mark.parametrize("first", range(0, 30, 5))
def test_a_random_walk_of_operations_keeps_the_batch_tree_after_each(first: int) -> None:
    for seed in range(first, first + 5):
        walk(seed, 250)
