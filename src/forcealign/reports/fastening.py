"""Library side of ``forcealign fasten``: one trial, printed attempt by attempt."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.episode import FasteningSimulator
from forcealign.fasten.predictors import CoarseToFine, OraclePredictor, ZeroPredictor, learned_predictor
from forcealign.fasten.records import FasteningTrial, TrialResult
from forcealign.reports.probe import local_meshcat, write_json, write_recording
from forcealign.scenario import PlanarPose, ScenarioConfig


def make_predictor(
    model: Path | None, reference: str | None, true_pose: PlanarPose, config: FasteningConfig, fine_model: Path | None = None
):
    """A trained model folder (with scan-and-turn, the coarse scan model and optionally
    the fine one), or one of the references that check the loop: 'oracle' (told the
    true pose) or 'zero'."""
    scan_turn = config.scan_turn
    if model is not None:
        if scan_turn is None:
            return learned_predictor(str(model))
        fine = None if fine_model is None else learned_predictor(str(fine_model))
        return CoarseToFine(learned_predictor(str(model)), fine, scan_turn.fine_range)
    if reference == "oracle":
        return OraclePredictor(true_pose, "misalignment" if scan_turn is None else "misalignment_E")
    return ZeroPredictor()


def summarize_trial(result: TrialResult) -> str:
    mm = lambda pose: f"({pose[0] * 1e3:+.2f} mm, {pose[1] * 1e3:+.2f} mm, {math.degrees(pose[2]):+.2f} deg)"  # noqa: E731
    error = np.subtract(result.initial_estimate, result.true_pose)
    lines = [f"estimate error {mm(error)}"]
    for k, a in enumerate(result.attempt_log, start=1):
        off = np.subtract(a.estimate, result.true_pose)
        what = "engaged" if a.engaged else ("aborted at the force limit" if a.aborted else "missed")
        if a.turned:
            what = f"turned in place, {what}"
        if a.landed == "surface":
            what = f"{what} (landed beside the head)"
        said = f"; model says off by {mm(a.correction)}{' (OOD)' if a.ood else ''}" if not (a.engaged or a.aborted) else ""
        lines.append(f"attempt {k}: aim off by {mm(off)}: {what}, |F| {np.linalg.norm(a.wrench[:3]):.2f} N, peak {a.peak_force:.2f} N{said}")
    outcome = "success" if result.success else f"failed ({result.failure_cause}{': ' + result.error if result.error else ''})"
    lines.append(f"{outcome} after {result.attempts} attempt(s); simulated {result.sim_time:.2f} s in {result.compute_time:.2f} s")
    return "\n".join(lines)


def run_fasten(
    scenario: ScenarioConfig,
    config: FasteningConfig,
    screw_offset: PlanarPose,
    estimate_error: PlanarPose,
    *,
    model: Path | None = None,
    reference: str | None = None,
    fine_model: Path | None = None,
    json_path: Path | None = None,
    record: Path | None = None,
) -> str:
    true_pose = scenario.scene.screw_pose + screw_offset
    meshcat = local_meshcat() if record is not None else None
    predictor = make_predictor(model, reference, true_pose, config, fine_model)
    simulator = FasteningSimulator(scenario, config, predictor, meshcat=meshcat)
    result = simulator.run(FasteningTrial(0, true_pose, true_pose + estimate_error))
    lines = [summarize_trial(result)]
    if json_path is not None:
        lines.append(f"wrote {write_json(json_path, result.to_dict())}")
    if meshcat is not None:
        lines.append(f"wrote {write_recording(meshcat, record)}")
    return "\n".join(lines)
