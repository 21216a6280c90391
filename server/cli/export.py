"""`vantage export` (SPEC 2.6): a `vantage explore` folder or a stored mission as MCAP, E57 or
the mission's zip archive."""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from server.cli.common import CliError, log

FORMATS = ("mcap", "e57", "zip")


def _service(data_dir: Path | None):
    """A MissionService over an existing data folder (as `vantage serve` would open it)."""
    from server.missions.service import MissionService
    from server.settings import Settings
    from server.storage.blobs import BlobStore
    from server.storage.db import make_engine, session_factory

    settings = Settings(**({"data_dir": data_dir} if data_dir is not None else {}))
    if not settings.database_path.is_file():
        raise CliError(
            f"no Vantage database at {settings.database_path} (pass --data-dir, the folder "
            "`vantage serve --data-dir` used)"
        )
    engine = make_engine(settings.database_url)
    return MissionService(settings, session_factory(engine), BlobStore(settings.blob_dir))


def _default_out(source: str, folder: Path | None, fmt: str) -> Path:
    if folder is not None:
        return folder / (f"{folder.name}.zip" if fmt == "zip" else f"mission.{fmt}")
    return Path(f"mission-{source}.{fmt}")


def _write_stream(chunks, out: Path) -> None:
    tmp = out.with_name(f".{out.name}.part")
    with open(tmp, "wb") as f:
        for chunk in chunks:
            f.write(chunk)
    tmp.replace(out)


def _export(args: argparse.Namespace) -> None:
    from server.missions.formats.files import parse_include, write_format
    from server.missions.formats.source import SourceError, from_folder, from_service

    folder = Path(args.source) if Path(args.source).is_dir() else None
    if folder is None and not args.source.isdigit():
        raise CliError(f"{args.source} is neither a `vantage explore` folder nor a mission id")
    try:
        include = parse_include(args.include)
    except ValueError as exc:
        raise CliError(f"--include: {exc}") from None
    out = args.out or _default_out(args.source, folder, args.format)
    if out.is_dir():
        out = out / _default_out(args.source, folder, args.format).name
    started = time.perf_counter()
    try:
        if folder is not None:
            record = from_folder(folder)
            if args.format == "zip":
                from server.missions.formats.files import folder_archive

                with tempfile.TemporaryDirectory() as tmp:
                    _write_stream(folder_archive(folder, record, include, Path(tmp)), out)
            else:
                write_format(record, args.format, out)
        else:
            service = _service(args.data_dir)
            mission_id = int(args.source)
            if args.format == "zip":
                from server.missions.export import mission_archive

                _write_stream(mission_archive(service, mission_id, include=include), out)
            else:
                write_format(from_service(service, mission_id), args.format, out)
    except SourceError as exc:
        raise CliError(str(exc)) from exc
    except LookupError as exc:
        raise CliError(f"{exc} in {args.data_dir or 'the data folder'}") from exc
    except OSError as exc:
        raise CliError(f"cannot write {out}: {exc.strerror or exc}") from exc
    seconds = time.perf_counter() - started
    log(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) in {seconds:.1f} s")
    print(out)


def add_export(commands) -> None:
    export = commands.add_parser(
        "export", help="write a run or stored mission as MCAP (ROS 2), E57 or zip"
    )
    export.add_argument(
        "source", metavar="RUN", help="a `vantage explore --out` folder, or a stored mission's id"
    )
    export.add_argument("--format", choices=FORMATS, default="mcap")
    export.add_argument(
        "--out",
        type=Path,
        help="file or folder (default: inside RUN when it is a folder, else the current one)",
    )
    export.add_argument(
        "--data-dir",
        type=Path,
        help="the server's data folder, for a mission id (default: VANTAGE_DATA_DIR or ./data)",
    )
    export.add_argument("--include", help="zip: extras to add, comma-separated (mcap,e57)")
    export.set_defaults(run=_export)
