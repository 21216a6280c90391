"""numba's on-disk kernel cache, made safe for several processes compiling at once.

numba keeps one index per cached function, mapping each compiled signature (and, for a
closure, its captured values) to a numbered data file. Saving reads the index, takes the
first free number and writes the index, then the data, with no lock between processes. Two
processes that compile two entries of one index at the same moment (`vantage benchmark`'s
workers starting together, or a server and its simulated robots) can both take number 1:
the index then names one entry's file and the file holds the other's code, and every later
process loads the wrong kernel without a word. `reward_kernels`' band passes, one closure
per band width under one index, were caught that way: CSQMI off by 0.1 %.

Importing `server` wraps numba's cache file in an advisory lock per index (fcntl, so
Linux and macOS): a save holds it exclusively from reading the index to writing the data,
a load holds it shared. numba's own behaviour is unchanged otherwise.

The lock does not cover a second hazard of closures: numba names a compiled function's
symbol by its qualified name and a counter of the compiling process, so closures of one
factory compiled in two processes can share a symbol, and a kernel calling both links one
in the other's place. A factory must name each closure before compiling it, as
`reward_kernels._band_pass` does.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os

from numba.core import caching

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; numba's cache stays as numba ships it
    fcntl = None

_CacheFile = caching.IndexDataCacheFile
_log = logging.getLogger(__name__)


@contextlib.contextmanager
def _index_lock(cache_file: _CacheFile, mode: int):
    """Hold `mode` (fcntl.LOCK_EX or LOCK_SH) on the index's lock file; no lock, and no
    error, where the cache folder cannot hold one or its file system cannot lock (numba
    then behaves as it ships, and the log says so once per folder)."""
    path = f"{cache_file._index_path}.lock"
    try:
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    except OSError as exc:
        _unlocked(path, exc)
        yield
        return
    try:
        try:
            fcntl.flock(fd, mode)
        except OSError as exc:
            _unlocked(path, exc)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


_UNLOCKED: set[str] = set()
"""Cache folders whose saves and loads went unlocked, each logged once."""


def _unlocked(path: str, exc: OSError) -> None:
    folder = os.path.dirname(path)
    if folder not in _UNLOCKED:
        _UNLOCKED.add(folder)
        _log.warning("numba cache in %s is not locked between processes: %s", folder, exc)


def _locked(method, mode: int):
    @functools.wraps(method)
    def locked(self, *args, **kwargs):
        with _index_lock(self, mode):
            return method(self, *args, **kwargs)

    locked.vantage_lock = mode
    return locked


def install() -> None:
    """Wrap numba's cache-file save and load in the index lock (once; idempotent)."""
    if fcntl is None or hasattr(_CacheFile.save, "vantage_lock"):
        return
    _CacheFile.save = _locked(_CacheFile.save, fcntl.LOCK_EX)
    _CacheFile.load = _locked(_CacheFile.load, fcntl.LOCK_SH)


install()
