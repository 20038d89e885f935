"""Domain -> rows -> domain keeps every node exactly, and the database enforces the tree."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sqlalchemy.exc import IntegrityError

from api.persistence import db
from api.persistence import repository as repo
from rworld.geometry import transforms as tf
from rworld.model.nodes import NodeKind, properties_from_dict
from rworld.model.tree import WorldTree, new_node


@pytest.fixture
def session(db_url: str):
    url = db_url
    db.upgrade(url)
    engine = db.make_engine(url)
    with db.make_sessionmaker(engine)() as s:
        yield s
    engine.dispose()


def sample_tree(rng: np.random.Generator) -> WorldTree:
    tree = WorldTree()
    props = properties_from_dict(
        NodeKind.OBJECT,
        {"mass": 1.25, "center_of_mass": [0.1, 0, 0], "bounding_box": {"size": [1, 2, 3]}},
    )
    names = [None]
    for i in range(30):
        T = tf.pose_from_rotation_translation(
            Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)
        )
        parent = names[int(rng.integers(len(names)))]
        tree.add(new_node(f"n{i}", "object", parent, "rigid" if i % 2 else "nonrigid", T, props))
        names.append(f"n{i}")
    return tree


def test_nodes_round_trip_exactly(session):
    tree = sample_tree(np.random.default_rng(7))
    world = repo.create_world(session, "w")
    repo.insert_nodes(session, world.id, list(tree))
    session.commit()
    loaded = repo.load_tree(session, repo.find_world(session, "w"))
    assert len(loaded) == len(tree)
    for node in tree:
        other = loaded.node(node.name)
        assert other.parent == node.parent and other.affixment == node.affixment
        assert other.properties == node.properties and other.version == node.version
        np.testing.assert_array_equal(other.pose, node.pose)  # bit for bit
        np.testing.assert_array_equal(other.nominal_pose, node.nominal_pose)


def test_database_refuses_a_missing_parent(session):
    world = repo.create_world(session, "w")
    orphan = new_node("orphan", "frame", "ghost")
    with pytest.raises(IntegrityError):
        repo.insert_nodes(session, world.id, [orphan])
        session.flush()


def test_deleting_a_node_cascades_down_its_subtree(session):
    world = repo.create_world(session, "w")
    repo.insert_nodes(
        session,
        world.id,
        [new_node("a", "frame"), new_node("b", "frame", "a"), new_node("c", "frame", "b")],
    )
    repo.delete_node(session, world.id, "a")
    session.commit()
    assert len(repo.load_tree(session, repo.find_world(session, "w"))) == 0


def test_a_reloaded_tree_keeps_the_order_of_nodes_and_children(session):
    """Re-parented, moved and re-created nodes come back from the database (PostgreSQL
    returns updated rows in any order unless asked) in the order the tree has them."""
    rng = np.random.default_rng(3)
    tree = sample_tree(rng)
    world = repo.create_world(session, "w")
    repo.insert_nodes(session, world.id, list(tree))
    for step in range(40):
        names = [n.name for n in tree]
        name = names[int(rng.integers(len(names)))]
        if step % 5 == 4:
            removed = tree.remove(name, cascade=True)
            repo.delete_node(session, world.id, name, removed)
            added = tree.add_many([new_node(f"new{step}", "frame", None)])
            repo.insert_nodes(session, world.id, added)
            continue
        forbidden = {name, *tree.descendants(name)}
        parents = ["world", *(n for n in names if n not in forbidden)]
        changed = tree.attach(name, parents[int(rng.integers(len(parents)))])
        changed += tree.move(names[int(rng.integers(len(names)))], np.eye(4))
        repo.update_nodes(session, world.id, changed)
        session.commit()
    loaded = repo.load_tree(session, repo.find_world(session, "w"))
    assert [n.name for n in loaded] == [n.name for n in tree]
    for name in ["world", *(n.name for n in tree)]:
        assert loaded.children(name) == tree.children(name), name
