"""Random frame trees for the benchmarks: random parents, at most ``max_depth`` deep."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from rworld.geometry import transforms as tf


def random_tree_spec(
    size: int, rng: np.random.Generator, max_depth: int = 50
) -> list[tuple[str, str | None, np.ndarray]]:
    """``size`` (name, parent or None, T_parent_node) triples, parents first."""
    depth = {None: 0}
    names: list[str | None] = [None]
    out = []
    rotations = Rotation.random(size, random_state=rng).as_matrix()
    translations = rng.normal(scale=0.5, size=(size, 3))
    for i in range(size):
        while True:
            parent = names[int(rng.integers(len(names)))]
            if depth[parent] < max_depth:
                break
        name = f"n{i}"
        depth[name] = depth[parent] + 1
        names.append(name)
        out.append((name, parent, tf.pose_from_rotation_translation(rotations[i], translations[i])))
    return out


def leaves(spec: list[tuple[str, str | None, np.ndarray]]) -> list[str]:
    parents = {p for _, p, _ in spec}
    return [name for name, _, _ in spec if name not in parents]
