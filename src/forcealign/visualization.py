"""Meshcat, kept on this machine: a local server and its recording saved as one HTML page."""

from __future__ import annotations

from pathlib import Path


def local_meshcat():
    """A Meshcat server on localhost only: Drake's default host is every interface."""
    from pydrake.geometry import Meshcat, MeshcatParams

    return Meshcat(MeshcatParams(host="localhost"))


def write_recording(meshcat, path: Path) -> Path:
    """The Meshcat scene and its recorded animation as one self-contained HTML page."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml())
    return path
