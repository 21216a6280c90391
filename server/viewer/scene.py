"""Placeholder until the viser scene lands: a bare viser server on the settings' host and port."""

from __future__ import annotations

from server.settings import Settings


def start_viewer(settings: Settings, service):
    """Start the viewer for the server's missions; the result has .stop() and .port."""
    import viser

    return viser.ViserServer(host=settings.host, port=settings.viser_port)
