"""Mission archives (SPEC 2.5): a zip written as a stream, in bounded memory.

Members are produced one at a time and handed on in chunks of about 1 MB; PNGs are stored
(already compressed), the rest deflated. manifest.json comes last, because it carries the
SHA-256 of every member, computed while they stream.
"""

from __future__ import annotations

import hashlib
import io
import json
import tempfile
import time
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHUNK_BYTES = 1 << 20


class _Sink:
    """A write-only, unseekable file for zipfile: it keeps bytes until they are taken."""

    def __init__(self):
        self.parts: list[bytes] = []
        self.size = 0

    def write(self, data) -> int:
        self.parts.append(bytes(data))
        self.size += len(data)
        return len(data)

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        out = b"".join(self.parts)
        self.parts, self.size = [], 0
        return out


@dataclass(frozen=True)
class Member:
    """One archive member: its name and a function yielding its bytes."""

    name: str
    chunks: Callable[[], Iterable[bytes]]
    compress: bool = True


def zip_stream(members: Iterable[Member], manifest: Callable[[dict], dict]) -> Iterator[bytes]:
    """Yield the zip's bytes; `manifest(checksums)` gives manifest.json's content at the end."""
    sink = _Sink()
    checksums: dict[str, dict] = {}
    stamp = time.localtime()[:6]
    with zipfile.ZipFile(sink, "w", allowZip64=True) as zf:
        for member in [*members, None]:
            if member is None:
                text = json.dumps(manifest(checksums), indent=1).encode()
                member = Member("manifest.json", lambda text=text: [text])
            info = zipfile.ZipInfo(member.name, stamp)
            info.compress_type = zipfile.ZIP_DEFLATED if member.compress else zipfile.ZIP_STORED
            digest, size = hashlib.sha256(), 0
            with zf.open(info, "w", force_zip64=True) as out:
                for chunk in member.chunks():
                    digest.update(chunk)
                    size += len(chunk)
                    out.write(chunk)
                    if sink.size >= CHUNK_BYTES:
                        yield sink.take()
            if member.name != "manifest.json":
                checksums[member.name] = {"sha256": digest.hexdigest(), "bytes": size}
            if sink.size:
                yield sink.take()
    yield sink.take()


def npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def map_files(states: np.ndarray, geometry, write_map) -> dict[str, bytes]:
    """map.yaml + map.pgm as bytes, via the ROS map writer."""
    with tempfile.TemporaryDirectory() as tmp:
        write_map(Path(tmp) / "map.yaml", states, geometry)
        return {p.name: p.read_bytes() for p in Path(tmp).iterdir()}
