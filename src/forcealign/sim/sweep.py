"""Settled wrench against a misalignment swept along one axis (the paper's Figure 3)."""

from __future__ import annotations

import numpy as np

from forcealign.control.record import ProbeResult
from forcealign.scenario import PlanarAxis, PlanarPose
from forcealign.sim.episode import ProbeRequest, SimulatedRobot


def sweep(
    simulator: SimulatedRobot, axis: PlanarAxis, start: float, stop: float, steps: int
) -> list[ProbeResult]:
    """Probe at ``steps`` misalignments evenly spaced from ``start`` to ``stop`` along ``axis``."""
    if axis not in ("x", "y", "theta"):
        raise ValueError(f"sweep axis {axis!r} is not one of 'x', 'y', 'theta'")
    if steps < 2:
        raise ValueError(f"sweep steps must be >= 2, got {steps}")
    return [
        simulator.run(ProbeRequest(PlanarPose(**{axis: float(value)})))
        for value in np.linspace(start, stop, steps)
    ]
