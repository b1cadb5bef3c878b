"""Looking inside a probe: where Drake's contact surfaces carry the load, and what each
tilt of a scan reads. For benchmarks and tests that explain a reading; the probe itself
does not use it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from forcealign.control.record import in_frame_of
from forcealign.control.search import ForceRegulated, contact_offset
from forcealign.control.trajectory import PoseTrajectory
from forcealign.scenario import SCAN_DIRECTIONS, PlanarPose, ScanConfig
from forcealign.sim.episode import ProbeRequest, ProbeSimulator


def centre_of_pressure(simulator: ProbeSimulator) -> tuple[np.ndarray, int, np.ndarray]:
    """(x, y) of the vertical load's centre over all hydroelastic surfaces (W, m), their count, and each
    surface's vertical load (N) on the bit."""
    plant = simulator.scene.plant
    context = plant.GetMyContextFromRoot(simulator.context)
    results = plant.get_contact_results_output_port().Eval(context)
    centroids, loads = [], []
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        centroids.append(info.contact_surface().centroid()[:2])
        loads.append(abs(info.F_Ac_W().translational()[2]))
    if not loads:
        return np.full(2, np.nan), 0, np.zeros(0)
    loads_array = np.array(loads)
    return (np.array(centroids) * loads_array[:, None]).sum(axis=0) / loads_array.sum(), len(loads), loads_array


def scan_by_tilt(
    simulator: ProbeSimulator, misalignment: PlanarPose, scan: ScanConfig, directions: tuple[int, ...] | None = None
) -> list[dict[str, Any]]:
    """A probe (descent and settle; ``simulator``'s scenario should have no scan of its own), then
    the tilts of :meth:`ProbeSimulator.scan` in ``directions`` (default all six, in order), each
    read as the scan reads it. Per tilt, in the estimate's frame: ``recorded`` (the scan's contact
    offset, from the wrench), ``cop`` (Drake's centre of pressure from the bit axis), ``lateral``
    (the lateral force, N), ``fz`` and ``drift`` (how far the tip has moved since the scan began)."""
    simulator.run(ProbeRequest(misalignment))
    yaw = (simulator.scenario.scene.screw_pose + misalignment).theta
    accommodation, context = simulator.scene.accommodation, simulator.accommodation_context
    X_level = accommodation.commanded_pose(context)
    trajectory = PoseTrajectory(X_level, start_time=simulator.time)
    reads = []
    for k in range(SCAN_DIRECTIONS) if directions is None else directions:
        axis = np.array([math.cos(yaw + k * math.pi / 3.0), math.sin(yaw + k * math.pi / 3.0), 0.0])
        X_tilted = RigidTransform(RotationMatrix(AngleAxis(scan.tilt, axis)).multiply(X_level.rotation()), X_level.translation())
        trajectory.then_move_to(X_tilted, scan.move_duration).then_hold(scan.hold_duration)
        reads.append(trajectory.end_time)
        trajectory.then_move_to(X_level, scan.move_duration)
    accommodation.set_trajectory(context, ForceRegulated(trajectory, scan.axial))
    frame = PlanarPose(theta=yaw)
    p_start = simulator.tip_pose().translation()
    rows = []
    for t in reads:
        simulator.advance_to(t)
        wrench = simulator.wrench()
        tip = simulator.tip_pose().translation()
        cop, _, _ = centre_of_pressure(simulator)
        rows.append({
            "recorded": in_frame_of(frame, contact_offset(wrench, simulator.scenario.fastener.bit_length, scan.min_contact_force)),
            "cop": in_frame_of(frame, cop - tip[:2]),
            "lateral": in_frame_of(frame, wrench[:2]),
            "fz": float(wrench[2]),
            "drift": in_frame_of(frame, tip[:2] - p_start[:2]),
        })
    return rows
