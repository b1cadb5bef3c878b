"""Meshcat, kept on this machine: a local server and its recording saved as one HTML page."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from forcealign.scenario import PlanarPose, ScenarioConfig

# Where the recording's camera looks from, relative to the head top (m, in W): in front of
# the screw, to its side and above, about 10 cm away, so the socket fills a tenth of the
# view and the scan's tilts, the turn and the seat show; the arm comes in from -x, behind.
CAMERA_OFFSET_W = np.array([0.06, -0.07, 0.045])


def local_meshcat():
    """A Meshcat server on localhost only: Drake's default host is every interface."""
    from pydrake.geometry import Meshcat, MeshcatParams

    return Meshcat(MeshcatParams(host="localhost"))


def head_top(scenario: ScenarioConfig, screw: PlanarPose) -> np.ndarray:
    """p_W of the centre of the head's top face with the screw at ``screw``."""
    return np.array([screw.x, screw.y, scenario.scene.surface_height + scenario.fastener.head_height])


def write_recording(meshcat, path: Path, look_at: np.ndarray | None = None) -> Path:
    """The Meshcat scene and its recorded animation as one self-contained HTML page; with
    ``look_at`` (p_W, e.g. :func:`head_top`) it opens framed on that point from
    :data:`CAMERA_OFFSET_W`, not on the whole cell."""
    if look_at is not None:
        meshcat.SetCameraPose(np.asarray(look_at) + CAMERA_OFFSET_W, np.asarray(look_at))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(meshcat.StaticHtml())
    return path
