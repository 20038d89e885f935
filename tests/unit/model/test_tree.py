import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rworld.errors import (
    AffixmentCycleError,
    DuplicateNameError,
    HasChildrenError,
    InputError,
    NotFoundError,
)
from rworld.geometry import transforms as tf
from rworld.model.nodes import WORLD, Affixment, NodeKind
from rworld.model.tree import WorldTree, new_node, path_product


def pose(x=0.0, y=0.0, z=0.0, rotvec=(0.0, 0.0, 0.0)):
    return tf.pose_from_rotation_translation(Rotation.from_rotvec(rotvec).as_matrix(), [x, y, z])


@pytest.fixture
def cell() -> WorldTree:
    """table (world) -> fixture (rigid) -> part (nonrigid) -> mark (rigid frame)."""
    tree = WorldTree()
    tree.add(new_node("table", "object", None, "rigid", pose(1, 0, 0.8, (0, 0, 0.3))))
    tree.add(new_node("fixture", "object", "table", "rigid", pose(0.2, 0.1, 0.05, (0.1, 0, 0))))
    tree.add(new_node("part", "object", "fixture", "nonrigid", pose(0, 0, 0.02, (0, 0, 1.0))))
    tree.add(new_node("mark", "frame", "part", "rigid", pose(0.01, 0, 0)))
    return tree


def test_world_pose_is_the_product_along_the_path(cell):
    expected = cell.node("table").pose @ cell.node("fixture").pose @ cell.node("part").pose
    np.testing.assert_allclose(cell.world_pose("part"), expected, atol=1e-15)


def test_relative_pose_equals_explicit_path_product(cell):
    T = cell.relative_pose("mark", "fixture")
    np.testing.assert_allclose(T, path_product(cell, "fixture", "mark"), atol=1e-14)
    np.testing.assert_allclose(
        T, np.linalg.inv(cell.world_pose("fixture")) @ cell.world_pose("mark"), atol=1e-14
    )


def test_nonrigid_move_moves_the_node_alone_and_descendants_follow(cell):
    fixture_before = cell.world_pose("fixture").copy()
    mark_in_part = cell.relative_pose("mark", "part")
    target = pose(0.5, 0.5, 1.0)
    changed = cell.move("part", target)
    assert [n.name for n in changed] == ["part"]
    np.testing.assert_allclose(cell.world_pose("part"), target, atol=1e-14)
    np.testing.assert_allclose(cell.world_pose("fixture"), fixture_before, atol=1e-15)
    np.testing.assert_allclose(cell.relative_pose("mark", "part"), mark_in_part, atol=1e-14)


def test_rigid_move_moves_the_assembly_root(cell):
    # mark is rigid on part, part is nonrigid: the assembly root is part.
    assert cell.rigid_root("mark") == "part"
    # fixture is rigid on table, table's parent is the world: the root is table.
    assert cell.rigid_root("fixture") == "table"
    fixture_in_table = cell.relative_pose("fixture", "table")
    target = pose(2, 2, 2, (0, 0.2, 0))
    changed = cell.move("fixture", target)
    assert [n.name for n in changed] == ["table"]
    np.testing.assert_allclose(cell.world_pose("fixture"), target, atol=1e-14)
    np.testing.assert_allclose(cell.relative_pose("fixture", "table"), fixture_in_table, atol=1e-14)


def test_move_relative_to_another_frame(cell):
    target = pose(0.1, 0, 0)
    cell.move("part", target, relative_to="table")
    np.testing.assert_allclose(cell.relative_pose("part", "table"), target, atol=1e-14)


def test_move_relative_to_a_frame_that_moves_with_it_is_refused(cell):
    with pytest.raises(InputError, match="moves with it"):
        cell.move("part", pose(), relative_to="mark")


def test_attach_keeping_world_pose(cell):
    before = cell.world_pose("part").copy()
    cell.attach("part", "table", "rigid", keep="world")
    assert cell.node("part").parent == "table"
    np.testing.assert_allclose(cell.world_pose("part"), before, atol=1e-14)
    np.testing.assert_allclose(cell.node("part").nominal_pose, cell.node("part").pose)


def test_attach_keeping_relative_pose(cell):
    relative = cell.node("part").pose.copy()
    cell.attach("part", "table", "rigid", keep="relative")
    np.testing.assert_allclose(cell.node("part").pose, relative)
    np.testing.assert_allclose(cell.world_pose("part"), cell.world_pose("table") @ relative)


def test_detach_keeps_world_pose_and_frees_the_node(cell):
    before = cell.world_pose("mark").copy()
    cell.detach("mark")
    node = cell.node("mark")
    assert node.parent == WORLD and node.affixment is Affixment.NONRIGID
    np.testing.assert_allclose(cell.world_pose("mark"), before, atol=1e-14)


def test_cycles_are_refused_and_change_nothing(cell):
    revision = cell.revision
    with pytest.raises(AffixmentCycleError):
        cell.attach("table", "mark")
    with pytest.raises(AffixmentCycleError):
        cell.attach("part", "part")
    assert cell.revision == revision and cell.node("table").parent == WORLD


def test_delete_refused_with_children_unless_cascading(cell):
    with pytest.raises(HasChildrenError):
        cell.remove("fixture")
    assert cell.remove("fixture", cascade=True) == ["fixture", "part", "mark"]
    assert "part" not in cell and cell.children("table") == []


def test_duplicate_and_unknown_names(cell):
    with pytest.raises(DuplicateNameError):
        cell.add(new_node("part", "object"))
    with pytest.raises(NotFoundError):
        cell.add(new_node("x", "object", "nowhere"))
    with pytest.raises(NotFoundError):
        cell.world_pose("nowhere")


def test_batch_is_all_or_nothing(cell):
    good = new_node("a", NodeKind.FRAME, "table")
    child = new_node("b", NodeKind.FRAME, "a")
    orphan = new_node("c", NodeKind.FRAME, "missing")
    with pytest.raises(NotFoundError, match="#2"):
        cell.add_many([good, child, orphan])
    assert "a" not in cell
    cell.add_many([good, child])
    assert cell.node("b").parent == "a"


def test_every_change_increments_the_revision_and_clears_the_cache(cell):
    revision = cell.revision
    cell.world_pose("mark")
    cell.move("part", pose(0, 0, 3))
    assert cell.revision == revision + 1
    np.testing.assert_allclose(cell.world_pose("mark")[:3, 3], [0.01, 0, 3], atol=1e-14)


def test_nominal_pose_kept_beside_current(cell):
    nominal = cell.node("part").nominal_pose.copy()
    cell.move("part", pose(9, 9, 9))
    np.testing.assert_allclose(cell.node("part").nominal_pose, nominal)
    assert not np.allclose(cell.node("part").pose, nominal)


def test_version_counts_changes_of_a_node(cell):
    assert cell.node("part").version == 1
    cell.move("part", pose(1, 1, 1))
    assert cell.node("part").version == 2


def test_rows_in_any_order_load_parents_first():
    tree = WorldTree()
    tree.add(new_node("a", "frame"))
    tree.add(new_node("b", "frame", "a"))
    tree.add(new_node("c", "frame", "b"))
    reloaded = WorldTree(reversed(list(tree)), revision=tree.revision)
    assert reloaded.ancestors("c") == ["b", "a", WORLD]
