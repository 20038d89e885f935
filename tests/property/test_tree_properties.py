"""Tree queries equal explicit products; moves and attaches keep what they promise."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from rworld.geometry import transforms as tf
from rworld.model.tree import WorldTree, new_node


def random_tree(seed: int, size: int) -> tuple[WorldTree, np.random.Generator]:
    rng = np.random.default_rng(seed)
    tree = WorldTree()
    names = ["world"]
    for i in range(size):
        parent = names[int(rng.integers(len(names)))]
        T = tf.pose_from_rotation_translation(
            Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)
        )
        affixment = "rigid" if rng.random() < 0.6 else "nonrigid"
        tree.add(new_node(f"n{i}", "frame", None if parent == "world" else parent, affixment, T))
        names.append(f"n{i}")
    return tree, rng


def explicit_world_pose(tree: WorldTree, name: str) -> np.ndarray:
    chain = [name, *tree.ancestors(name)][:-1]
    T = np.eye(4)
    for step in reversed(chain):
        T = T @ tree.node(step).pose
    return T


seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(2, 40))
def test_relative_pose_equals_product_along_the_path(seed, size):
    tree, rng = random_tree(seed, size)
    a, b = (f"n{int(i)}" for i in rng.integers(size, size=2))
    expected = np.linalg.inv(explicit_world_pose(tree, a)) @ explicit_world_pose(tree, b)
    np.testing.assert_allclose(tree.relative_pose(b, a), expected, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(2, 40))
def test_a_move_lands_the_node_and_keeps_rigid_relations(seed, size):
    tree, rng = random_tree(seed, size)
    name = f"n{int(rng.integers(size))}"
    root = tree.rigid_root(name)
    assembly = [root, *tree.descendants(root)]
    outside = [n.name for n in tree if n.name not in assembly]
    inner_before = {n: tree.relative_pose(n, root) for n in assembly}
    outside_before = {n: tree.world_pose(n).copy() for n in outside}
    target = tf.pose_from_rotation_translation(
        Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)
    )
    changed = tree.move(name, target)
    assert [n.name for n in changed] == [root]
    np.testing.assert_allclose(tree.world_pose(name), target, atol=1e-9)
    for n, T in inner_before.items():
        np.testing.assert_allclose(tree.relative_pose(n, root), T, atol=1e-9)
    for n, T in outside_before.items():
        np.testing.assert_allclose(tree.world_pose(n), T, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(3, 40), st.booleans())
def test_attach_keeps_world_or_relative_pose(seed, size, keep_world):
    tree, rng = random_tree(seed, size)
    name = f"n{int(rng.integers(size))}"
    forbidden = {name, *tree.descendants(name)}
    candidates = [n.name for n in tree if n.name not in forbidden]
    if not candidates:
        return
    parent = candidates[int(rng.integers(len(candidates)))]
    world_before = tree.world_pose(name).copy()
    relative_before = tree.node(name).pose.copy()
    tree.attach(name, parent, keep="world" if keep_world else "relative")
    if keep_world:
        np.testing.assert_allclose(tree.world_pose(name), world_before, atol=1e-9)
    else:
        np.testing.assert_allclose(tree.relative_pose(name, parent), relative_before, atol=1e-9)


def shape(tree: WorldTree) -> tuple[list[str], dict[str, list[str]]]:
    """The tree's orders: its nodes, and every node's (and the world's) children."""
    return [n.name for n in tree], {p: tree.children(p) for p in ["world", *(n.name for n in tree)]}


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(3, 30))
def test_a_tree_rebuilt_from_its_nodes_in_order_is_the_same_tree(seed, size):
    """What a reload from the database (rows in creation order) or another process sees:
    children in creation order, whatever was re-parented, removed or added since."""
    tree, rng = random_tree(seed, size)
    created = size
    for _ in range(3 * size):
        names = [n.name for n in tree]
        name = names[int(rng.integers(len(names)))] if names else None
        action = rng.random() if names else 1.0
        if action < 0.6:  # re-parent, under the world or a node outside its subtree
            forbidden = {name, *tree.descendants(name)}
            parents = ["world", *(n for n in names if n not in forbidden)]
            tree.attach(name, parents[int(rng.integers(len(parents)))])
        elif action < 0.8:
            tree.remove(name, cascade=True)
        else:
            tree.add(new_node(f"n{created}", "frame", name, "rigid", np.eye(4)))
            created += 1
        rebuilt = WorldTree(list(tree))
        assert shape(rebuilt) == shape(tree)
        for n in tree:
            assert rebuilt.children(n.name) == sorted(
                tree.children(n.name), key=lambda c: int(c[1:])
            )
