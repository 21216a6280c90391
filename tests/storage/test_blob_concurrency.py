"""The blob store under concurrent writers: the same blob from many threads and processes at
once is stored once, every writer succeeds, and no temporary file is left behind."""

from __future__ import annotations

import multiprocessing
import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

from server.storage.blobs import TEMP_SUFFIX, BlobStore

BLOBS = [bytes([k]) * 200_000 + b"panorama" for k in range(20)]
"""Twenty distinct 200 kB blobs: each is a fresh race for the writers."""


def _files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file())


def _put_all(root: str, start_at: float) -> list[str]:
    """Every blob of BLOBS, from one writer that starts at the same moment as the others."""
    store = BlobStore(Path(root))
    time.sleep(max(0.0, start_at - time.time()))
    return [store.put(data) for data in BLOBS]


def test_same_blobs_from_many_threads(tmp_path):
    store = BlobStore(tmp_path / "blobs")
    barrier = threading.Barrier(8)

    def writer(_: int) -> list[str]:
        barrier.wait()
        return [store.put(data) for data in BLOBS]

    with ThreadPoolExecutor(8) as pool:
        results = list(pool.map(writer, range(8)))
    assert all(digests == results[0] for digests in results)
    assert [store.get(d) for d in results[0]] == BLOBS
    files = _files(tmp_path / "blobs")
    assert len(files) == len(BLOBS)
    assert not [f for f in files if f.name.endswith(TEMP_SUFFIX)]


def test_same_blobs_from_several_processes(tmp_path):
    root = tmp_path / "blobs"
    start_at = time.time() + 1.5  # after every spawned process has imported the store
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(4, mp_context=context) as pool:
        futures = [pool.submit(_put_all, str(root), start_at) for _ in range(4)]
        results = [f.result(timeout=60) for f in futures]
    assert all(digests == results[0] for digests in results)
    store = BlobStore(root)
    assert [store.get(d) for d in results[0]] == BLOBS
    assert len(_files(root)) == len(BLOBS)


def test_a_damaged_blob_is_rewritten_by_the_next_put(tmp_path):
    store = BlobStore(tmp_path / "blobs")
    digest = store.put(b"colour image")
    store.path(digest).write_bytes(b"colour imag")  # e.g. a disk error
    assert store.put(b"colour image") == digest
    assert store.get(digest) == b"colour image"
