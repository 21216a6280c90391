"""The world catalog keeps uploaded worlds in a least-recently-used cache bounded by bytes, and
rebuilds a dropped one from its stored map; built-in worlds stay loaded, uncounted."""

from __future__ import annotations

import numpy as np
import pytest
from test_api_errors import MAP_YAML, room_pgm

from server.missions.worlds_catalog import WorldCatalog, WorldInfo, world_bytes
from server.storage import crud
from server.storage.blobs import BlobStore
from server.storage.db import make_engine, migrate, session_factory
from server.storage.models import UploadedMap
from server.worlds.errors import WorldError

SIDE = 100
WORLD_BYTES = SIDE * SIDE * 4
"""A SIDE x SIDE world: a bool solid mask and three bytes of paint per cell."""


@pytest.fixture
def stored(tmp_path):
    """(sessions, blobs) with three uploaded SIDE x SIDE maps: a, b and c."""
    url = f"sqlite:///{tmp_path / 'v.sqlite3'}"
    migrate(url)
    engine = make_engine(url)
    sessions, blobs = session_factory(engine), BlobStore(tmp_path / "blobs")
    digest = blobs.put(room_pgm(SIDE))
    with sessions() as session:
        for name in "abc":
            session.add(
                UploadedMap(
                    name=name,
                    yaml_text=MAP_YAML,
                    image_sha256=digest,
                    rows=SIDE,
                    cols=SIDE,
                    resolution_m=0.05,
                )
            )
        session.commit()
    yield sessions, blobs
    engine.dispose()


def test_uploaded_worlds_are_evicted_least_recently_used_first(stored):
    catalog = WorldCatalog(*stored, cache_bytes=2 * WORLD_BYTES)
    a = catalog.get("a")
    assert world_bytes(a) == WORLD_BYTES
    catalog.get("b")
    assert catalog.cached() == (["a", "b"], 2 * WORLD_BYTES)
    assert catalog.get("a") is a  # a cache hit, and now the most recent
    catalog.get("c")
    assert catalog.cached() == (["a", "c"], 2 * WORLD_BYTES)  # b was the oldest
    b = catalog.get("b")  # rebuilt from the stored map
    assert catalog.cached() == (["c", "b"], 2 * WORLD_BYTES)
    np.testing.assert_array_equal(b.solid, a.solid)


def test_builtin_worlds_stay_and_do_not_count(stored):
    catalog = WorldCatalog(*stored, cache_bytes=WORLD_BYTES)
    lab = catalog.get("lab")
    catalog.get("a")
    catalog.get("b")
    assert catalog.cached() == (["b"], WORLD_BYTES)
    assert catalog.get("lab") is lab


def test_world_info_outlives_eviction_and_a_zero_budget_caches_nothing(stored):
    catalog = WorldCatalog(*stored, cache_bytes=0)
    world = catalog.get("a")
    assert catalog.cached() == ([], 0)
    for blob in stored[1].root.rglob("*"):
        if blob.is_file():
            blob.unlink()  # a rebuild would fail now
    info = catalog.info("a")  # known without rebuilding the world
    assert (info.geometry, info.starts) == (world.geometry, world.starts)
    assert info.free_area_m2 == pytest.approx(world.free_area_m2)
    with pytest.raises(WorldError, match="unknown world 'zzz'"):
        catalog.get("zzz")


def test_a_restarted_catalog_lists_an_uploaded_world_from_its_stored_info(stored):
    """A map uploaded before its info was stored is built once, at its first listing, and
    its info stored; a later catalog (a restarted server) answers without building any."""
    first = WorldCatalog(*stored)
    built = first.get("a")
    listed = first.info("a")
    with stored[0]() as session:
        assert WorldInfo.from_json(crud.get_uploaded_map(session, name="a").info) == listed
    for blob in stored[1].root.rglob("*"):
        if blob.is_file():
            blob.unlink()  # a rebuild would fail now
    restarted = WorldCatalog(*stored)
    assert restarted.info("a") == listed
    assert (listed.geometry, listed.starts, listed.free_area_m2) == (
        built.geometry,
        built.starts,
        built.free_area_m2,
    )
    assert restarted.cached() == ([], 0)
