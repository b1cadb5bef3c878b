"""Where the settled torque about x at pure x offsets comes from.

With the screw on the x axis, the arm at a home posture symmetric about the x-z plane and
the head's rotation matched (dy = 0, dtheta = 0), the scene is mirror-symmetric about the
x-z plane, so the settled Fy and Mx would be zero. They are not (Mx about -0.05 to
-0.08 N m). This prints, per probe, the wrench F_So_W, the contact's centre from the wrench
(the scan's ``contact_offset``), the centre of pressure from Drake's hydroelastic contact
surfaces (force-weighted centroids, relative to the bit axis), the bit's tilt and its
lateral offset from the command, for variants that each remove one candidate cause:

  default            the nominal scene
  head and socket    the screw and estimate turned by 60 deg and by 180 deg: the same hexagons
  turned             (a symmetry of the geometry), but the bodies' volume meshes, whose
                     tetrahedra are not mirror-symmetric, are turned with them
  softer contact     the hydroelastic modulus 5e8 Pa instead of 5e9: a thicker compliant layer
  stiff wrist        rotational impedance x10: a tenth of the tilt a contact moment causes
  mirror             (dx, +dy) against (dx, -dy)

Beside the measured tilt it prints the tilt the impedance law predicts for the measured
wrench: at rest Lambda K e = W, so e = K^-1 Lambda^-1 W with Lambda^-1 = J M^-1 J^T, whose
off-diagonal blocks (set by the arm's mass distribution) turn a vertical load into a tilt.

    .venv/bin/python benchmarks/wrench_asymmetry.py [--offsets -10 -5 5 10]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from _common import machine
from forcealign.analysis.inspect import centre_of_pressure
from forcealign.control.search import contact_offset
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides
from forcealign.sim.episode import ProbeRequest, ProbeSimulator


def predicted_tilt(simulator: ProbeSimulator, q: np.ndarray, wrench_So_W: np.ndarray) -> np.ndarray:
    """The rotation (about W's x and y, mrad) that the impedance law yields under the wrench on the
    bit, from its static compliance K^-1 Lambda^-1 at the joint angles ``q``."""
    from pydrake.multibody.tree import JacobianWrtVariable

    plant, frame = simulator.scene.control_plant, simulator.scene.control_arm.tip_frame
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    world = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world)
    Lambda_inv = J @ np.linalg.solve(plant.CalcMassMatrix(context), J.T)
    p_WT = frame.CalcPoseInWorld(context).translation()
    p_WSo = simulator.scene.control_arm.sensor_frame.CalcPoseInWorld(context).translation()
    force, moment_So = wrench_So_W[:3], wrench_So_W[3:]
    moment_T = moment_So + np.cross(p_WSo - p_WT, force)  # the same wrench about the tip
    gains = simulator.scenario.controller
    K = np.concatenate([gains.rotational_stiffness, gains.translational_stiffness])
    return (Lambda_inv @ np.concatenate([moment_T, force]) / K)[:2] * 1e3


def probe(simulator: ProbeSimulator, screw: PlanarPose, misalignment: PlanarPose) -> dict:
    result = simulator.run(ProbeRequest(misalignment=misalignment, screw_pose=screw))
    X_WT = simulator.tip_pose()
    z_T = X_WT.rotation().matrix()[:, 2]
    cop, surfaces, loads = centre_of_pressure(simulator)
    wrench = np.array(result.wrench)
    tip = X_WT.translation()
    estimate = screw + misalignment
    return {
        "wrench": wrench,
        "offset_from_wrench_mm": contact_offset(wrench, simulator.scenario.fastener.bit_length, 0.5) * 1e3,
        "cop_from_axis_mm": (cop - tip[:2]) * 1e3,
        "surfaces": surfaces,
        "loads": loads,
        # The bit's axis z_T points down; its tilt about W's x and y axes (mrad).
        "tilt_mrad": np.array([math.atan2(z_T[1], -z_T[2]), math.atan2(-z_T[0], -z_T[2])]) * 1e3,
        "tip_off_command_mm": (tip[:2] - np.array([estimate.x, estimate.y])) * 1e3,
        "predicted_tilt_mrad": predicted_tilt(simulator, np.array(result.q), wrench),
    }


def row(label: str, dx_mm: float, p: dict) -> str:
    f = p["wrench"]
    return (
        f"{label:<22} {dx_mm:6.1f} | Fx {f[0]:6.3f} Fy {f[1]:6.3f} Fz {f[2]:6.2f} Mx {f[3]:7.4f} My {f[4]:7.4f} | "
        f"r_wrench ({p['offset_from_wrench_mm'][0]:6.2f}, {p['offset_from_wrench_mm'][1]:6.2f}) mm  "
        f"CoP ({p['cop_from_axis_mm'][0]:6.2f}, {p['cop_from_axis_mm'][1]:6.2f}) mm  surfaces {p['surfaces']} "
        f"loads {np.array2string(p['loads'], precision=1)} | tilt ({p['tilt_mrad'][0]:5.2f}, {p['tilt_mrad'][1]:5.2f}) mrad, "
        f"predicted ({p['predicted_tilt_mrad'][0]:5.2f}, {p['predicted_tilt_mrad'][1]:5.2f}) "
        f"tip-cmd ({p['tip_off_command_mm'][0]:6.3f}, {p['tip_off_command_mm'][1]:6.3f}) mm"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--offsets", type=float, nargs="+", default=[-10.0, -5.0, 5.0, 10.0], help="dx in mm")
    parser.add_argument("--variants", nargs="+", default=None, help="labels to run (default: all)")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    nominal = ScenarioConfig().scene.screw_pose
    variants = [
        ("default", ScenarioConfig(), 0.0),
        ("turned 60 deg", ScenarioConfig(), math.pi / 3),
        ("turned 180 deg", ScenarioConfig(), math.pi),
        ("softer (5e8 Pa)", apply_overrides(ScenarioConfig(), ["contact.hydroelastic_modulus=5.0e8"]), 0.0),
        ("stiff wrist (K_rot x10)", apply_overrides(ScenarioConfig(), ["controller.rotational_stiffness=[9000, 9000, 9000]"]), 0.0),
    ]
    for label, scenario, turn in variants:
        if args.variants and not any(label.startswith(v) for v in args.variants):
            continue
        simulator = ProbeSimulator(scenario)
        screw = nominal + PlanarPose(theta=turn)
        for dx in args.offsets:
            print(row(label, dx, probe(simulator, screw, PlanarPose(x=dx * 1e-3))), flush=True)
    if args.variants and "mirror" not in args.variants:
        return
    simulator = ProbeSimulator(ScenarioConfig())
    print("mirror pairs (dx, +dy) and (dx, -dy): a scene symmetric about x-z gives Fy, Mx, Mz of opposite sign")
    for dx, dy in ((-5.0, 2.0), (5.0, 2.0), (0.0, 5.0)):
        for sign in (1.0, -1.0):
            p = probe(simulator, nominal, PlanarPose(x=dx * 1e-3, y=sign * dy * 1e-3))
            print(row(f"mirror dy={sign * dy:+.1f}", dx, p), flush=True)


if __name__ == "__main__":
    main()
