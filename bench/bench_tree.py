"""The world tree in process: relative-pose lookups, building, a move under 10,000 descendants.

Baseline: pytransform3d's ``TransformManager`` (what a user would reach for), on the
same tree. It rebuilds all shortest paths on every new edge, so a 10,000-node tree does
not finish in minutes: it is compared at 1,000 nodes, and our 10,000-node figures stand
beside it. The numpy floor ``inv(W_a) @ W_b`` with precomputed world poses is shown too.
"""

from __future__ import annotations

import time

import numpy as np
from pytransform3d.transform_manager import TransformManager

from bench.harness import Result, median_time
from bench.trees import leaves, random_tree_spec
from rworld.model.tree import WorldTree, new_node

LOOKUPS = 2000


def build_ours(spec) -> WorldTree:
    tree = WorldTree()
    tree.add_many(new_node(name, "frame", parent, "rigid", T) for name, parent, T in spec)
    return tree


def build_pytransform3d(spec) -> TransformManager:
    tm = TransformManager(check=False)
    for name, parent, T in spec:
        # pytransform3d reads the other way round: add_transform(child, parent, T_parent_child).
        tm.add_transform(name, parent or "world", T)
    return tm


def per_call(fn, pairs) -> float:
    """Median seconds of one call over the given argument pairs (after a warm pass)."""
    for a, b in pairs[:100]:
        fn(a, b)
    times = np.empty(len(pairs))
    for i, (a, b) in enumerate(pairs):
        start = time.perf_counter()
        fn(a, b)
        times[i] = time.perf_counter() - start
    return float(np.median(times))


def leaf_pairs(spec, rng, count=LOOKUPS):
    tips = leaves(spec)
    return [(tips[int(i)], tips[int(j)]) for i, j in rng.integers(len(tips), size=(count, 2))]


def run() -> list[Result]:
    rng = np.random.default_rng(2026)
    results = []

    # 1,000 nodes, side by side with pytransform3d.
    spec_1k = random_tree_spec(1000, rng)
    start = time.perf_counter()
    tm = build_pytransform3d(spec_1k)
    pt3d_build = time.perf_counter() - start
    ours_build = median_time(lambda: build_ours(spec_1k), repeat=5)
    results.append(
        Result(
            "build 1,000-node tree",
            ours_build * 1e3,
            "ms",
            "pytransform3d add_transform",
            pt3d_build * 1e3,
        )
    )
    tree_1k = build_ours(spec_1k)
    pairs = leaf_pairs(spec_1k, rng)
    for name in {n for pair in pairs for n in pair}:
        tree_1k.world_pose(name)  # warm the cache
    pt3d = per_call(lambda a, b: tm.get_transform(b, a), pairs)
    ours = per_call(lambda a, b: tree_1k.relative_pose(b, a), pairs)
    # Check both answer the same before comparing their speed.
    a, b = pairs[0]
    np.testing.assert_allclose(tree_1k.relative_pose(b, a), tm.get_transform(b, a), atol=1e-9)
    results.append(
        Result(
            "leaf-to-leaf pose, 1,000 nodes, warm",
            ours * 1e6,
            "µs",
            "pytransform3d get_transform",
            pt3d * 1e6,
        )
    )

    # 10,000 nodes, up to 50 deep: our figure against the numpy floor.
    spec_10k = random_tree_spec(10_000, rng)
    tree = build_ours(spec_10k)
    pairs = leaf_pairs(spec_10k, rng)
    world = {n: tree.world_pose(n).copy() for pair in pairs for n in pair}
    floor = per_call(lambda a, b: np.linalg.inv(world[a]) @ world[b], pairs)
    ours = per_call(lambda a, b: tree.relative_pose(b, a), pairs)
    results.append(
        Result(
            "leaf-to-leaf pose, 10,000 nodes, warm",
            ours * 1e6,
            "µs",
            "numpy inv(W_a) @ W_b, cached",
            floor * 1e6,
            target="<= 20 µs",
        )
    )
    cold = []
    for a, b in pairs[:500]:
        tree._bump()  # a change elsewhere: the world-pose cache is emptied
        start = time.perf_counter()
        tree.relative_pose(b, a)
        cold.append(time.perf_counter() - start)
    results.append(
        Result("leaf-to-leaf pose, 10,000 nodes, cold cache", float(np.median(cold)) * 1e6, "µs")
    )

    # A move of a node with 10,000 descendants changes one node; then a leaf lookup.
    chain = WorldTree()
    chain.add(new_node("base", "object", None, "nonrigid"))
    chain.add_many(new_node(n, "frame", p or "base", "rigid", T) for n, p, T in spec_10k)
    tip = leaves(spec_10k)[0]
    chain.world_pose(tip)
    target = np.eye(4)
    target[:3, 3] = [1.0, 2.0, 3.0]
    changed = chain.move("base", target)
    start = time.perf_counter()
    chain.relative_pose(tip, "world")
    after = time.perf_counter() - start
    results.append(
        Result("move under 10,000 descendants: nodes changed", len(changed), "nodes", target="1")
    )
    results.append(Result("leaf lookup right after that move", after * 1e6, "µs", target="<= 1 ms"))
    return results
