"""Random well-formed trees for the grammar's property tests."""
from __future__ import annotations

import numpy as np

from snakebot_ros.gp.tree import FUNCTIONS, Tree


def random_tree(rng: np.random.Generator, max_depth: int, terminals: tuple[str, ...], *,
                low: float = -2.0, high: float = 2.0, zero_fraction: float = 0.0) -> Tree:
    """A random tree grown to at most ``max_depth``, constants uniform in [low, high] (exactly 0
    with probability ``zero_fraction``, to exercise the protected division)."""
    names = list(FUNCTIONS)
    nodes: list[str | float] = []
    # Depths of the subtrees still to grow; popping from the end keeps prefix order.
    pending = [1]
    while pending:
        level = pending.pop()
        if level < max_depth and (level == 1 or rng.random() < 0.7):
            name = names[rng.integers(len(names))]
            nodes.append(name)
            pending.extend([level + 1] * FUNCTIONS[name])
        elif rng.random() < 0.3:
            if zero_fraction and rng.random() < zero_fraction:
                nodes.append(0.0)
            else:
                nodes.append(float(rng.uniform(low, high)))
        else:
            nodes.append(terminals[rng.integers(len(terminals))])
    return tuple(nodes)
