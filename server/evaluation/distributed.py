"""`vantage benchmark --ray [ADDRESS]`: the benchmark's runs as tasks on a Ray cluster.

Every task runs one RunSpec in a temporary folder on whichever machine Ray picks, and
returns the run's summary with the files of its run folder; the caller writes them into
OUT/runs/... itself. So the run folders (and what a later benchmark reuses from them) and
the report are the same as the process pool's, and the workers need no shared file system.
What a run reads from earlier runs travels with its task: its own folder (a finished run is
reused only on the caller, which then submits nothing) and, for augmented frontier, the
frontier run's folder with the drive it replays. A world given as a YAML path travels too
(the YAML and its image), so generated and uploaded plans need not exist on the workers.

Ray is the optional `distributed` extra (docs/distributed.md says why Ray and not Dask).
"""

from __future__ import annotations

import os
import socket
import tempfile
from concurrent.futures import Future
from pathlib import Path

from server.evaluation.runs import (
    AUGMENTED,
    NOT_RUN,
    RunSpec,
    finished_only,
    not_done,
    run_safely,
    serve_world,
)


class ClusterError(RuntimeError):
    """Ray is not installed, or its cluster cannot be joined (the message says which)."""


NOT_INSTALLED = (
    "vantage benchmark --ray needs Ray: pip install 'vantage[distributed]' (or ray>=2.40)"
)


def pack(folder: Path) -> dict[str, bytes]:
    """Every file under folder by its relative path ({} when there is no folder)."""
    if not folder.is_dir():
        return {}
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def unpack(files: dict[str, bytes], folder: Path) -> None:
    """Write pack's files under folder, each through a temporary name and a rename, so a
    reader (or a kill) never sees half a summary.json."""
    for name, data in files.items():
        path = folder / name
        if ".." in Path(name).parts or Path(name).is_absolute():
            raise ValueError(f"run file {name!r} is outside its folder")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.part")
        tmp.write_bytes(data)
        os.replace(tmp, path)


def world_files(world: str) -> dict[str, bytes]:
    """A YAML world's YAML and image (by file name), {} for a built-in name."""
    import yaml

    path = Path(world)
    if path.suffix not in (".yaml", ".yml"):
        return {}
    image = Path(yaml.safe_load(path.read_text())["image"])
    image = image if image.is_absolute() else path.parent / image
    return {path.name: path.read_bytes(), image.name: image.read_bytes()}


def task_inputs(spec: RunSpec, root: Path) -> dict[str, dict[str, bytes]]:
    """{folder relative to root: its files} of what the run reads besides its world."""
    folders = [spec.folder(root)]
    if spec.planner == AUGMENTED:
        folders.append(spec.folder(root).parent.parent / "frontier" / spec.folder(root).name)
    return {str(f.relative_to(root)): pack(f) for f in folders}


def run_task(
    spec: RunSpec, inputs: dict[str, dict[str, bytes]], world: dict[str, bytes], threads: int
) -> tuple[dict, dict[str, bytes]]:
    """The worker's side: (summary, files of the run folder) of spec run in a scratch root
    holding inputs; world is world_files of a YAML world (loaded under its original path
    name, so the summary's settings match the caller's)."""
    import numba

    from server.worlds.world import load_world

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    with tempfile.TemporaryDirectory(prefix="vantage-run-") as scratch:
        root = Path(scratch)
        for rel, files in inputs.items():
            unpack(files, root / rel)
        if world and not Path(spec.world.world).exists():
            unpack(world, root / "world")
            serve_world(
                spec.world.world, load_world(str(root / "world" / Path(spec.world.world).name))
            )
        done = run_safely(spec, root)
        return done, pack(spec.folder(root))


JOIN_TIMEOUT_S = 5.0


def _reachable(address: str) -> None:
    """ClusterError at once when host:port (GCS) or ray://host:port (Ray Client) does not
    answer: ray.init itself retries for minutes before it gives up."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=JOIN_TIMEOUT_S):
            return
    except ValueError:
        raise ClusterError(
            f"--ray {address}: give auto, host:port (the head's GCS, 6379) or ray://host:10001"
        ) from None
    except OSError as exc:
        raise ClusterError(f"cannot join the Ray cluster at {address}: {exc}") from None


class RayRuns:
    """The benchmark's runs as Ray tasks, one CPU each; a context manager like the pool.

    address None starts a local cluster of `jobs` CPUs (stopped on exit); "auto" or
    "ray://host:10001" or "host:6379" joins a running one, whose size decides the parallelism.
    """

    def __init__(self, address: str | None, jobs: int):
        try:
            import ray
        except ImportError:
            raise ClusterError(NOT_INSTALLED) from None
        self.ray = ray
        self.address = address
        self.jobs = jobs
        self._task = None
        self._threads = 1

    def __enter__(self) -> RayRuns:
        ray = self.ray
        os.environ.setdefault("RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO", "0")
        if self.address is None:
            ray.init(num_cpus=self.jobs, include_dashboard=False, log_to_driver=False)
        else:
            _reachable(self.address)
            try:
                ray.init(address=self.address, log_to_driver=False)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                raise RuntimeError(
                    f"cannot join the Ray cluster at {self.address}: {exc}"
                ) from None
        # A local cluster shares this machine's cores as the pool does; on a real one each
        # task holds one CPU of its node, so one numba thread.
        local = self.address is None
        self._threads = max(1, (os.cpu_count() or 1) // self.jobs) if local else 1
        self._task = ray.remote(num_cpus=1, max_retries=1)(run_task)
        return self

    def __exit__(self, *exc) -> None:
        self.ray.shutdown()

    def submit(self, spec: RunSpec, root: Path) -> Future:
        """A Future of the run's summary, set once its files are written under root."""
        result: Future = Future()
        done = finished_only(spec, root)
        if done.get("error") != NOT_RUN:  # reused here, as run_one would: nothing to ship
            result.set_result(done)
            return result
        ref = self._task.remote(
            spec, task_inputs(spec, root), world_files(spec.world.world), self._threads
        )

        def gather(remote: Future) -> None:
            try:
                summary, files = remote.result()
                unpack(files, spec.folder(root))
                result.set_result(summary)
            except Exception as exc:  # a lost worker or a write error: one failed run
                result.set_result(not_done(spec, f"{type(exc).__name__}: {exc}"))

        ref.future().add_done_callback(gather)
        return result
