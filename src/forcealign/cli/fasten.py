"""``forcealign fasten``: one trial, printed attempt by attempt."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from forcealign.cli.errors import check_probe
from forcealign.cli.probe import write_json
from forcealign.fasten import registry
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.episode import FasteningSimulator
from forcealign.fasten.records import FasteningTrial, TrialResult
from forcealign.scenario import PlanarPose, ScenarioConfig
from forcealign.visualization import local_meshcat, write_recording


def make_predictor(
    model: Path | None, reference: str | None, true_pose: PlanarPose, config: FasteningConfig, fine_model: Path | None = None
):
    """The predictor the strategy reads: its trained models (``registry.predictor_for``),
    or one of the references that check the loop: 'oracle' (told the true pose) or 'zero'."""
    strategy = registry.of(config.strategy)
    if model is not None:
        fine = None if fine_model is None else str(fine_model)
        return registry.predictor_for(strategy, str(model), fine)()
    if reference == "oracle":
        return registry.predictor("oracle", true_pose=true_pose.as_tuple(), target=strategy.target)()
    return registry.predictor("zero")()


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
    check_probe(result.status == "ok", result.error, "the screw pose and estimate")
    lines = [summarize_trial(result)]
    if json_path is not None:
        lines.append(f"wrote {write_json(json_path, result.to_dict())}")
    if meshcat is not None:
        lines.append(f"wrote {write_recording(meshcat, record)}")
    return "\n".join(lines)
