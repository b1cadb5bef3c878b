"""A bad option is refused before anything heavy loads: one line, exit 2, and neither Drake
nor torch imported. Each case runs in a fresh interpreter, since this test process has
long since imported both."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("pydrake", "torch", "ray", "mujoco")
PROBE = f"""
import json, sys
from forcealign.cli.main import main
sys.argv = ["forcealign", *json.loads(sys.argv[1])]
try:
    main()
    code = 0
except SystemExit as exc:
    code = exc.code
print(json.dumps({{"code": code, "heavy": [m for m in {HEAVY!r} if m in sys.modules]}}))
"""

CASES = {
    "simulate, a non-finite offset": (["simulate", "--dx", "nan"], "--dx nan: must be a finite number"),
    "simulate, a step out of range": (["simulate", "--set", "simulation.time_step=0.5"], "valid range: > 0.0 and <= 0.02 s"),
    "fasten, a contradiction": (["fasten", "--robot", "memq://", "--record", "r.html", "--reference", "zero"], "--record records the simulation"),
    "fasten, a bad scenario value": (["fasten", "--reference", "zero", "--set", "probe.standoff=-1"], "probe.standoff: Input should be greater than 0"),
    "fasten, a bad robot value": (
        ["fasten", "--robot", "memq://", "--station", "--dry-run", "--set", "robot.max_force=-3"], "robot.max_force: Input should be greater than 0"),
    "fasten, a bad strategy value": (
        ["fasten", "--strategy", "scan-turn", "--reference", "zero", "--strategy-set", "turn_within=0.5"], "strategy.turn_within"),
    "fasten, touch-off points that could both land on the head": (
        ["fasten", "--strategy", "scan-turn", "--reference", "zero", "--strategy-set", "touch_off_offsets=[[0, 0.04], [0.01, 0.04]]"],
        "strategy.touch_off_offsets (0.0, 0.04) and (0.01, 0.04) m are 10.0 mm apart"),
    "fasten, a remote station": (["fasten", "--robot", "udpm://239.255.76.67:7667", "--station", "--dry-run"], "needs --robot memq://"),
    "station, an in-process bus": (["station", "--robot", "memq://"], "a memq:// bus lives inside one process"),
    "station, a URL in --set": (
        ["station", "--robot", "udpm://239.255.76.67:7667?ttl=0", "--set", "robot.url=memq://"], "--set robot.url: give the URL with --robot"),
    "fasten, a URL in --set": (
        ["fasten", "--robot", "udpm://239.255.76.67:7667?ttl=0", "--dry-run", "--set", "robot.url=memq://"], "--set robot.url: give the URL"),
    "station, a negative delay": (
        ["station", "--robot", "udpm://239.255.76.67:7667?ttl=0", "--status-delay-periods", "-1"], "--status-delay-periods = -1: give 0 to 100"),
    "evaluate, a fine model for the paper's method": (
        ["evaluate", "--model", "m", "--task", "fixed", "--out", "o", "--fine-model", "f"], "--fine-model is for a scan strategy"),
    "robustness, no model": (["robustness", "--out", "o"], "give --paper-model, --scan-model (or --scan-reference) or both"),
    "robustness, a scan model and a reference": (
        ["robustness", "--out", "o", "--scan-model", "m", "--scan-reference", "oracle"], "give one of --scan-model or --scan-reference"),
    "robustness, an oracle spread too wide": (
        ["robustness", "--out", "o", "--scan-reference", "oracle", "--oracle-error", "0.003", "0.02"], "--oracle-error 0.02: each spread"),
    "evaluate, neither a model nor a reference": (["evaluate", "--task", "xyt", "--out", "o"], "give exactly one of --model DIR or --reference"),
    "evaluate, an oracle error without the oracle": (
        ["evaluate", "--task", "xyt", "--out", "o", "--reference", "zero", "--oracle-error", "0.001", "0.001"],
        "--oracle-error goes with --reference oracle"),
    "evaluate, a fine model with a reference": (
        ["evaluate", "--task", "xyt", "--out", "o", "--reference", "oracle", "--strategy", "scan-turn", "--fine-model", "f"],
        "--fine-model goes with --model"),
    "robustness, a fine model alone": (["robustness", "--out", "o", "--scan-fine-model", "f"], "--scan-fine-model goes with --scan-model"),
    "robustness, an oracle error without the oracle": (
        ["robustness", "--out", "o", "--paper-model", "m", "--oracle-error", "0.001", "0"], "--oracle-error goes with --scan-reference oracle"),
    "evaluate, a non-finite oracle error": (
        ["evaluate", "--task", "xyt", "--out", "o", "--reference", "oracle", "--oracle-error", "nan", "0"], "--oracle-error nan"),
    "robustness, an unknown level": (["robustness", "--out", "o", "--paper-model", "m", "--level", "thrice"], "--level"),
    "robustness, an unknown perturbation": (["robustness", "--out", "o", "--paper-model", "m", "--perturb", "rain"], "unknown perturbation 'rain'"),
    "reproduce, an unknown scale": (["reproduce", "--scale", "huge", "--out", "o"], "huge"),
    "robustness, a page to update that is missing": (
        ["robustness", "--out", "o", "--paper-model", "m", "--update", "missing.md"], "--update missing.md: no such file"),
    "collect, two sources": (["collect", "--out", "o", "--preset", "fixed-xyt-s", "--spec", "s.yaml"], "give exactly one of --preset NAME or --spec"),
    "sweep, one step": (["sweep", "--steps", "1"], "--steps 1: must be >= 2"),
    "simulate, an unknown engine": (["simulate", "--engine", "bullet"], "'bullet' is not one of 'drake', 'mujoco'"),
    "simulate, a MuJoCo recording": (["simulate", "--engine", "mujoco", "--record", "r.html"], "a Meshcat recording needs --engine drake"),
    "fasten, an engine on a robot": (["fasten", "--robot", "memq://", "--station", "--dry-run", "--engine", "mujoco"], "with --robot the arm is at the URL"),
    "fasten, an engine set on a robot": (
        ["fasten", "--robot", "memq://", "--station", "--dry-run", "--set", "simulation.engine=mujoco"], "--set simulation.engine"),
    "station, a MuJoCo station": (
        ["station", "--robot", "udpm://239.255.76.67:7667?ttl=0", "--set", "simulation.engine=mujoco"], "in drake only"),
    "simulate, a MuJoCo step that does not divide the control step": (
        ["simulate", "--engine", "mujoco", "--set", "mujoco.time_step=0.003"], "must divide simulation.time_step"),
    "fit, an unknown fastener": (["fit", "--out", "o", "--fastener", "M9"], "unknown fastener 'M9'; the fasteners are: paper-9/16, paper-9/16-standard"),
    "fit, a dimension missing": (["fit", "--out", "o", "--head-across-flats", "0.016"], "--head-height, --socket-across-flats missing"),
    "fit, a socket smaller than its head": (
        ["fit", "--out", "o", "--head-across-flats", "0.016", "--head-height", "0.006", "--socket-across-flats", "0.015"],
        "fastener.socket_across_flats = 0.015 m must exceed"),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_a_bad_option_is_one_line_before_anything_heavy_loads(tmp_path, case):
    args, expected = CASES[case]
    run = subprocess.run([sys.executable, "-c", PROBE, json.dumps(args)], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    report = json.loads(run.stdout.strip().splitlines()[-1])
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert report["code"] == 2, (run.stdout, run.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], run.stderr
    assert report["heavy"] == [], f"{case} loaded {report['heavy']} before refusing"
