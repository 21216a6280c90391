"""numba's kernel cache with two processes saving into one index at once (server/numba_cache.py).

Two processes each compile one closure of a factory (one index, two entries) and save it
into an empty cache, stepped through the interleaving that corrupts numba's own cache: both
read the empty index, the first writes its index, the second writes its index and its data,
then the first writes its data, into the same file. A third process then loads both. With
the lock the second waits for the first (each step below waits at most STEP_S for the other),
and both kernels load with their own code.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

STEP_S = 3.0
REPO = Path(__file__).resolve().parents[1]

KERNELS = """
from numba import njit

def make(width):
    @njit(cache=True)
    def kernel(x):
        return x * 10 + width
    return kernel

KERNELS = {1: make(1), 2: make(2)}
"""

SAVER = """
import os, sys, time
from pathlib import Path

import server  # installs the lock
from numba.core import caching

role, flags, step_s = sys.argv[1], Path(sys.argv[2]), float(sys.argv[3])
other = "B" if role == "A" else "A"
File = caching.IndexDataCacheFile
saving = False

def wait_for(name):
    end = time.monotonic() + step_s
    while not (flags / name).exists() and time.monotonic() < end:
        time.sleep(0.02)

def hooked(method, before=None, after=None):
    def run(self, *args):
        if saving and before:
            before()
        out = method(self, *args)
        if saving and after:
            after()
        return out
    return run

File._load_index = hooked(
    File._load_index, after=lambda: ((flags / f"read_{role}").touch(), wait_for(f"read_{other}"))
)
if role == "A":
    File._save_index = hooked(File._save_index, after=lambda: (flags / "indexed_A").touch())
    File._save_data = hooked(File._save_data, before=lambda: wait_for("data_B"))
else:
    File._save_index = hooked(File._save_index, before=lambda: wait_for("indexed_A"))
    File._save_data = hooked(File._save_data, after=lambda: (flags / "data_B").touch())

save = File.save
def flagged_save(self, *args):
    global saving
    saving = True
    try:
        return save(self, *args)
    finally:
        saving = False
File.save = flagged_save

import kernels
width = 1 if role == "A" else 2
print(kernels.KERNELS[width](3))
"""

LOADER = """
import server
import kernels
print(kernels.KERNELS[1](3), kernels.KERNELS[2](3))
print(sum(sum(k.stats.cache_hits.values()) for k in kernels.KERNELS.values()))
"""


def test_two_processes_saving_into_one_index_each_keep_their_own_kernel(tmp_path):
    (tmp_path / "kernels.py").write_text(KERNELS)
    (tmp_path / "saver.py").write_text(textwrap.dedent(SAVER))
    flags = tmp_path / "flags"
    flags.mkdir()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(REPO)])
    savers = [
        subprocess.Popen(
            [sys.executable, "saver.py", role, str(flags), str(STEP_S)],
            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        for role in "AB"
    ]  # fmt: skip
    outs = [saver.communicate(timeout=120) for saver in savers]
    assert [saver.returncode for saver in savers] == [0, 0], outs
    assert [out.strip() for out, _ in outs] == ["31", "32"]
    # Every step happened: both read the index while saving, and the second saver's data
    # went in, so the loader below reads what the interleaving left.
    assert {p.name for p in flags.iterdir()} >= {"read_A", "read_B", "indexed_A", "data_B"}
    loaded = subprocess.run(
        [sys.executable, "-c", LOADER], cwd=tmp_path, env=env, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert loaded.returncode == 0, loaded.stderr
    values, hits = loaded.stdout.split("\n")[:2]
    assert values == "31 32"
    assert hits == "2"  # both came from the cache, not compiled again


def test_a_folder_that_cannot_hold_the_lock_is_used_unlocked_and_logged_once(tmp_path, caplog):
    """Where the lock file cannot be made, numba's save still runs, and the log names the
    folder once, however many saves follow."""
    import fcntl
    from types import SimpleNamespace

    from server import numba_cache

    missing = tmp_path / "gone"
    cache_file = SimpleNamespace(_index_path=str(missing / "kernel.nbi"))
    ran = []
    with caplog.at_level("WARNING", logger="server.numba_cache"):
        for _ in range(3):
            with numba_cache._index_lock(cache_file, fcntl.LOCK_EX):
                ran.append(True)
    assert ran == [True, True, True]
    logged = [r.getMessage() for r in caplog.records if r.name == "server.numba_cache"]
    assert len(logged) == 1 and str(missing) in logged[0] and "not locked" in logged[0]
