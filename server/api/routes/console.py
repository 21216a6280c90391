"""Routes the browser console needs beyond SPEC 2.5 (map previews, reward images, sizes)."""

from __future__ import annotations

from fastapi import APIRouter

router = APIRouter(prefix="/api", tags=["console"])
