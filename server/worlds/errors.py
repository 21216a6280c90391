"""The one error type of world loading, shared by the map reader and the world builder, and
how a library's error reads in ours."""

from __future__ import annotations

import re

OBJECT_REPR = re.compile(r" ?<[^<>]* at 0x[0-9a-f]+>")


def without_addresses(text: str) -> str:
    """A library's message without the objects it quotes by address (Pillow's "cannot
    identify image file <_io.BytesIO object at 0x7f...>"): internal detail, not the problem."""
    return OBJECT_REPR.sub("", text)


class WorldError(ValueError):
    """A world that cannot be made or used; the message names the problem and the file or start."""
