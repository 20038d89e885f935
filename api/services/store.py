"""Per-process cache of world trees, valid for one stored revision, and the
read and write brackets every service call goes through.

A lookup costs one indexed SELECT of the world's revision; the tree (and its
cached world poses) is reloaded only when another process or a rolled-back
write left the cache behind. A write claims the world first
(:func:`~api.persistence.repository.claim_world`), so writers are serialised
in the database and in this process, changes the cached tree, writes the
changed rows and commits once. If anything fails after the tree changed, the
cache entry is dropped: the next request reloads what was committed.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from sqlalchemy.orm import Session

from api.persistence import repository as repo
from api.persistence.repository import WorldRecord
from rworld.model.tree import WorldTree


@dataclass
class WorldView:
    """What a service call sees of one world: its record and its tree."""

    world: WorldRecord | None
    world_id: int
    tree: WorldTree


class TreeCache:
    """World trees by world id, each with the lock that guards it in this process."""

    def __init__(self) -> None:
        self._trees: dict[int, WorldTree] = {}
        self._locks: dict[int, threading.RLock] = {}
        self._guard = threading.Lock()

    def lock(self, world_id: int) -> threading.RLock:
        with self._guard:
            return self._locks.setdefault(world_id, threading.RLock())

    def fresh(self, session: Session, world_id: int, revision: int) -> WorldTree:
        """The tree of ``world_id`` at ``revision``, reloaded if the cache is behind."""
        tree = self._trees.get(world_id)
        if tree is None or tree.revision != revision:
            tree = repo.load_tree(session, (world_id, revision))
            self._trees[world_id] = tree
        return tree

    def evict(self, world_id: int) -> None:
        self._trees.pop(world_id, None)


@contextmanager
def reading(session: Session, cache: TreeCache, world_name: str) -> Iterator[WorldView]:
    """A consistent read of one world's tree (no write, no commit)."""
    world_id, revision = repo.world_revision(session, world_name)
    with cache.lock(world_id):
        yield WorldView(None, world_id, cache.fresh(session, world_id, revision))
    session.rollback()  # end the read transaction; nothing was written


@contextmanager
def writing(session: Session, cache: TreeCache, world_name: str) -> Iterator[WorldView]:
    """One write transaction on one world; commits when the block succeeds.

    The block changes ``view.tree`` through its methods (which change nothing
    when they refuse) and writes the rows it changed. On any failure the
    transaction rolls back, and the cached tree is dropped if it had changed.
    """
    try:
        world = repo.claim_world(session, world_name)
    except BaseException:
        session.rollback()
        raise
    with cache.lock(world.id):
        tree = cache.fresh(session, world.id, world.revision - 1)
        start = tree.revision
        try:
            yield WorldView(world, world.id, tree)
            tree.revision = world.revision
            session.commit()
        except BaseException:
            session.rollback()
            if tree.revision != start:
                cache.evict(world.id)
            raise
