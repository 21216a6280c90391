"""Export files on disk: writing one format, caching a stored mission's exports, and the
archive's `include` list."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from server.missions.formats.source import MissionRecord

EXTRA_FILES = {"mcap": "mission.mcap", "e57": "mission.e57"}
"""The optional archive members, by their `include` name, in archive order."""


def parse_include(text: str | None) -> tuple[str, ...]:
    """`"mcap,e57"` -> ("mcap", "e57") in archive order; ValueError naming an unknown value."""
    names = {part.strip() for part in (text or "").split(",") if part.strip()}
    unknown = sorted(names - EXTRA_FILES.keys())
    if unknown:
        raise ValueError(
            f"unknown include value(s) {', '.join(map(repr, unknown))}: expected a "
            f"comma-separated list of {', '.join(EXTRA_FILES)}"
        )
    return tuple(k for k in EXTRA_FILES if k in names)


def write_format(record: MissionRecord, kind: str, path: Path) -> dict:
    """Write `record` as `kind` ("mcap" or "e57") to path; returns the writer's summary."""
    if kind == "mcap":
        from server.missions.formats.mcap_export import write_mcap

        with open(path, "wb") as f:
            return write_mcap(record, f)
    if kind == "e57":
        from server.missions.formats.e57_export import write_e57

        return write_e57(record, path)
    raise ValueError(f"unknown export format {kind!r}")


def cached_format(folder: Path, kind: str, record: Callable[[], MissionRecord]) -> Path:
    """folder/<mission.mcap|mission.e57>, written once (from `record()`) and then reused; the
    folder's name must change whenever the mission does (see export.exports_dir)."""
    path = folder / EXTRA_FILES[kind]
    if path.exists():
        return path
    folder.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{kind}-", dir=folder))
    try:
        write_format(record(), kind, tmp / path.name)
        (tmp / path.name).replace(path)  # atomic: a concurrent build's file is as good
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def folder_archive(folder: Path, record: MissionRecord, include: tuple[str, ...], tmp: Path):
    """A `vantage explore` folder as a streamed zip: README.md, its files, the extras in
    `include` (written into tmp first) and manifest.json with every member's SHA-256."""
    from server.missions.formats.readme import RUN_FILES, archive_readme
    from server.storage.archive import Member, zip_stream

    readme = archive_readme(
        {"kind": "Run", "id": folder.name, "name": record.name, "world": record.world,
         "planner": record.planner, "status": "completed", "termination": record.termination},
        [r.name for r in record.robots],
        [(p.width, p.height, p.vertical_fov_deg, p.camera_height_m) for p in record.panoramas
         if p.width],
        record.planner_options,
        include,
        RUN_FILES,
    )  # fmt: skip
    skip = {*EXTRA_FILES.values(), f"{folder.name}.zip"}
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.name not in skip)

    def read(path: Path):
        with open(path, "rb") as f:
            while chunk := f.read(1 << 20):
                yield chunk

    members = [Member("README.md", lambda: [readme.encode()])]
    for p in files:
        name = p.relative_to(folder).as_posix()
        is_panorama = name.startswith("panoramas/") and p.suffix == ".json"
        chunks = (lambda p=p: [_described(p)]) if is_panorama else (lambda p=p: read(p))
        members.append(Member(name, chunks, p.suffix != ".png"))
    for kind in include:
        path = tmp / EXTRA_FILES[kind]
        members.append(
            Member(path.name, lambda kind=kind, path=path: _written(record, kind, path), False)
        )
    manifest = {"version": 1, "run": folder.name,
                "parameters": {"world": record.world, "planner": record.planner,
                               "seed": record.seed,
                               "planner_options": dict(record.planner_options)}}  # fmt: skip
    return zip_stream(members, lambda checksums: {**manifest, "files": checksums})


def _described(path: Path) -> bytes:
    """A run folder's panorama JSON with its camera model and T_map_panorama added."""
    import json

    from server.missions.formats.camera import panorama_documents

    meta = json.loads(path.read_text())
    extra = panorama_documents(
        meta["x"], meta["y"], meta["yaw"], meta["width"], meta["height"],
        meta.get("vertical_fov_deg", 45.0), meta.get("camera_height_m", 0.5),
    )  # fmt: skip
    return json.dumps({**meta, **extra}, indent=1).encode()


def _written(record: MissionRecord, kind: str, path: Path):
    write_format(record, kind, path)
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            yield chunk
