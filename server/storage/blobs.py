"""Content-addressed blob store: panorama PNGs as files named by their SHA-256 (docs/storage.md)."""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

TEMP_SUFFIX = ".tmp"
"""Writers' temporary files end so (`.<random>.tmp` beside the blob); a crash can leave one,
and deleting it is always safe."""


class BlobStoreError(RuntimeError):
    """The blob folder cannot be written (its path and the reason are in the message)."""


class BlobStore:
    """Files under root/ab/cdef... ; a blob is durable (fsynced) before its row is committed.

    A crash between the file and the commit leaves an unreferenced file, never a row without
    its image; identical images are stored once. Any number of threads and processes may
    write at once, the same blob too: each writes its own temporary file and renames it into
    place, and a writer that finds the blob already there removes its copy.
    """

    def __init__(self, root: Path):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def check_writable(self) -> None:
        """BlobStoreError naming the folder when a file cannot be written into it (checked
        at the server's start, not at a mission's first panorama)."""
        try:
            fd, probe = tempfile.mkstemp(prefix=".", suffix=TEMP_SUFFIX, dir=self.root)
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            raise BlobStoreError(
                f"cannot write panorama images into {self.root}: {exc.strerror or exc}"
            ) from None

    def path(self, digest: str) -> Path:
        if len(digest) != 64 or any(c not in "0123456789abcdef" for c in digest):
            raise ValueError(f"not a sha256 digest: {digest!r}")
        return self.root / digest[:2] / digest[2:]

    def put(self, data: bytes) -> str:
        """Store `data` durably; its SHA-256 (hex), which names it."""
        digest = hashlib.sha256(data).hexdigest()
        path = self.path(digest)
        if _holds(path, digest):
            return digest
        path.parent.mkdir(exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".", suffix=TEMP_SUFFIX, dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            if _holds(path, digest):  # another writer finished first: theirs is the same
                os.unlink(tmp)
                return digest
            os.replace(tmp, path)  # atomic; a concurrent identical replace is harmless
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
        return digest

    def get(self, digest: str) -> bytes:
        return self.path(digest).read_bytes()

    def exists(self, digest: str) -> bool:
        return self.path(digest).is_file()

    def open(self, digest: str):
        return open(self.path(digest), "rb")


def _holds(path: Path, digest: str) -> bool:
    """Whether the file at `path` exists with exactly the content `digest` names."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while chunk := f.read(1 << 20):
                h.update(chunk)
    except FileNotFoundError:
        return False
    return h.hexdigest() == digest
