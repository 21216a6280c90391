"""The one error type of world loading, shared by the map reader and the world builder."""

from __future__ import annotations


class WorldError(ValueError):
    """A world that cannot be made or used; the message names the problem and the file or start."""
