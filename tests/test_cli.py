"""The command line: outputs and files, and one clear line plus exit 2 for bad input."""

import base64
import json
import re

import pytest
from typer.testing import CliRunner

from figure_checks import assert_figure
from forcealign.cli.main import app
from test_data_helpers import write_fake_dataset

runner = CliRunner()
FAST = ["--set", "probe.descent_duration=1.0", "--set", "probe.settle_duration=0.5"]


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--set", "fastener.socket_across_flats=0.0140"], "must exceed fastener.head_across_flats"),
        (["--set", "fastener.head_across_flats=-0.01"], "fastener.head_across_flats: Input should be greater than 0"),
        (["--set", "simulation.solver=pgs"], "simulation.solver: Input should be 'sap', 'tamsi', 'lagged' or 'similar'"),
        (["--dx", "nan"], "--dx nan: must be a finite number"),
        (["--dtheta", "inf"], "--dtheta inf: must be a finite number"),
        (["--set", "fastener.head_acros_flats=0.01"], "fastener.head_acros_flats: unknown field; valid fields here: head_across_flats"),
        (["--set", "simulation.time_step=0.5"], "valid range: > 0.0 and <= 0.02 s"),
        (["--set", "timestep"], "must look like section.field=value"),
        (
            ["--set", "probe.approach_fraction=0.3", "--set", "probe.approach_height=0.002"],
            "probe.approach_height = 0.002 m must exceed probe.standoff",
        ),
        (["--config", "/nonexistent/scenario.yaml"], "no such file or preset; presets: default, paper, reference"),
        (["--config", "{tmp}/broken.yaml"], "broken.yaml: not valid YAML (expected ',' or '}'"),
        (["--set", "probe.scan={{"], "override 'probe.scan={': the value is not valid YAML"),
        (["--dx", "1.0"], "--dx 1 --dy 0 --dtheta 0: the arm cannot reach that pose (IkFailure"),
        (["--dx", "abc"], "Invalid value for '--dx'"),
        (["--json", "{tmp}"], "is a folder; give a file name"),
        (["--record", "{tmp}/broken.yaml/r.html"], "broken.yaml is a file, not a folder"),
    ],
)
def test_bad_config_is_one_clear_line_and_exit_2(tmp_path, args, expected):
    (tmp_path / "broken.yaml").write_text("simulation: {time_step: 0.01\n")
    args = [a.format(tmp=tmp_path) for a in args]
    result = runner.invoke(app, ["simulate", *args])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    assert expected in lines[0]
    assert "Traceback" not in result.output + result.stderr


def test_presets_load_and_match_their_documentation():
    from forcealign.scenario import ScenarioConfig, load_scenario

    assert load_scenario("default") == ScenarioConfig()
    paper, reference = load_scenario("paper"), load_scenario("reference")
    assert paper.simulation.solver == "tamsi" and paper.simulation.time_step == 0.001
    assert reference.simulation == paper.simulation.model_copy(update={"solver": "sap"})
    assert reference.probe == paper.probe
    assert paper.probe.descent_duration + paper.probe.settle_duration == 6.0


def test_config_file_and_override_precedence(tmp_path):
    config = tmp_path / "scenario.yaml"
    config.write_text("simulation:\n  time_step: 0.004\nprobe:\n  settle_duration: 1.0\n")
    out = tmp_path / "probe.json"
    result = runner.invoke(app, ["simulate", "--config", str(config), "--set", "simulation.time_step=0.005", "--json", str(out)])
    assert result.exit_code == 0, result.output
    record = json.loads(out.read_text())
    assert record["scenario"]["simulation"]["time_step"] == 0.005
    assert record["scenario"]["probe"]["settle_duration"] == 1.0
    assert record["result"]["sim_time"] <= 2.8 + 1.0 + 1e-9


def test_simulate_writes_json_plot_and_a_static_meshcat_recording(tmp_path):
    paths = {k: tmp_path / f"probe.{k}" for k in ("json", "png", "html")}
    result = runner.invoke(
        app,
        # At 10 ms a step, so that the series can be recorded at its 100 Hz.
        ["simulate", "--dx", "0.003", *FAST, "--set", "simulation.time_step=0.01", "--json", str(paths["json"]), "--plot", str(paths["png"]),
         "--record", str(paths["html"])],
    )
    assert result.exit_code == 0, result.output
    assert "settled force F_So_W" in result.output
    record = json.loads(paths["json"].read_text())["result"]
    assert record["status"] == "ok" and record["misalignment"] == [0.003, 0.0, 0.0]
    assert len(record["series_wrench"]) == len(record["series_time"])
    simulated = record["sim_time"] - record["series_time"][0]  # the free fall before pickup is not simulated
    assert abs(len(record["series_time"]) - 100.0 * simulated) <= 2  # 100 Hz series
    assert_figure(paths["png"])
    html = paths["html"].read_text()
    commands = b"".join(base64.b64decode(chunk) for chunk in re.findall(r"base64,([A-Za-z0-9+/=]+)", html))
    assert b"socket_bit" in commands and b"screw_head" in commands
    assert b"set_animation" in commands


def test_sweep_prints_a_row_per_offset_and_plots(tmp_path):
    plot = tmp_path / "sweep.png"
    result = runner.invoke(app, ["sweep", "--axis", "y", "--from", "-0.006", "--to", "0.006", "--steps", "3", *FAST, "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    rows = [line for line in result.output.splitlines() if line.strip().startswith(("-0.0060", "0.0000", "0.0060"))]
    assert len(rows) == 3
    assert_figure(plot)


@pytest.mark.parametrize(
    "args, expected", [(["--axis", "z"], "Invalid value for '--axis': 'z' is not one of 'x', 'y', 'theta'"), (["--steps", "1"], "--steps 1")]
)
def test_sweep_rejects_bad_arguments(args, expected):
    result = runner.invoke(app, ["sweep", *args])
    assert result.exit_code == 2
    assert expected in result.stderr


def test_datasets_lists_the_table_i_presets_with_their_counts():
    result = runner.invoke(app, ["datasets", "--cost", "0.2"])
    assert result.exit_code == 0, result.output
    rows = {line.split()[0]: line.split()[1] for line in result.output.splitlines()[2:] if line.strip()}
    assert rows["fixed-xyt-l"] == "68,921" and rows["fixed-xyt-s"] == "1,331"
    assert {"unfixed-xy-xyt-l", "unfixed-xy-xyt-s", "unfixed-xyt-xyt-l", "unfixed-xyt-xyt-s"} <= rows.keys()


@pytest.mark.parametrize(
    "args, expected",
    [
        (["collect", "--preset", "nope", "--out", "{tmp}/d"], "unknown dataset preset 'nope'"),
        (["collect", "--out", "{tmp}/d"], "give exactly one of --preset NAME or --spec FILE.yaml"),
        (["collect", "--preset", "smoke", "--out", "{tmp}/d", "--address", "auto"], "--address needs --backend ray"),
        (["train", "--data", "{tmp}/nowhere", "--out", "{tmp}/m"], "is not a forcealign dataset folder"),
        (["evaluate", "--model", "{tmp}/nowhere", "--task", "fixed", "--out", "{tmp}/e"], "not a forcealign model directory"),
        (["evaluate", "--model", "{tmp}/nowhere", "--task", "nope", "--out", "{tmp}/e"], "the presets are fixed, xy, xyt"),
        (["fasten", "--reference", "psychic"], "Invalid value for '--reference': 'psychic' is not one of 'oracle', 'zero'"),
        (["evaluate", "--model", "{tmp}/m", "--task", "xyt", "--out", "{tmp}/e", "--strategy", "guess"],
         "Invalid value for '--strategy': 'guess' is not one of 'paper', 'scan-turn'"),
        (["evaluate", "--model", "{tmp}/m", "--task", "xyt", "--out", "{tmp}/e", "--fine-model", "{tmp}/f"],
         "--fine-model is for a scan strategy (scan-turn), not --strategy paper"),
        (["evaluate", "--model", "{tmp}/nowhere", "--task", "xyt", "--out", "{tmp}/e", "--strategy", "scan-turn"],
         "not a forcealign model directory"),
        (["compare", "{tmp}/nowhere=ours"], "no readable evaluation summary"),
        (["fasten", "--model", "{tmp}/nowhere", "--strategy", "scan-turn"], "not a forcealign model directory"),
        (["fasten", "--reference", "oracle", "--strategy", "scan-turn", "--set", "probe.nosuch=1"], "probe.nosuch"),
        (["train", "--data", "{tmp}/a", "--data", "{tmp}/b", "--out", "{tmp}/m", "--subset", "5"],
         "--subset 5 takes one --data folder, got 2"),
        (["xy-study", "--data", "{tmp}/nowhere", "--out", "{tmp}/e"], "is not a forcealign dataset folder"),
        (["xy-study", "--data", "{tmp}/nowhere", "--out", "{tmp}/e", "--sizes", "3000 lots"],
         "--sizes 'lots': must be a sample count (e.g. 30000) or 'all'"),
        (["xy-study", "--data", "{tmp}/nowhere", "--out", "{tmp}/e", "--sizes", "1 all"], "each must be 'all' or an integer >= 2"),
        (["xy-study", "--data", "{tmp}/nowhere", "--out", "{tmp}/e", "--trials", "0"], "trials"),
        (["collect", "--preset", "smoke", "--out", "{tmp}/taken"], "--out {tmp}/taken: is a file"),
        (["train", "--data", "{tmp}/nowhere", "--out", "{tmp}/taken"], "--out {tmp}/taken: is a file"),
        (["evaluate", "--model", "{tmp}/nowhere", "--task", "xyt", "--out", "{tmp}/taken"], "--out {tmp}/taken: is a file"),
        (["reproduce", "--out", "{tmp}/taken/report"], "{tmp}/taken is a file, not a folder"),
        (["collect", "--spec", "{tmp}/broken.yaml", "--out", "{tmp}/d"], "broken.yaml: not valid YAML"),
        (["train", "--data", "{tmp}/nowhere", "--out", "{tmp}/m", "--config", "{tmp}/broken.yaml"], "not valid YAML"),
        (["evaluate", "--model", "{tmp}/nowhere", "--task", "{tmp}/broken.yaml", "--out", "{tmp}/e"], "not valid YAML"),
        (["sweep", "--from", "-0.01", "--to", "1.0", "--steps", "2"], "--axis x offset 1: the arm cannot reach that pose"),
        (["fasten", "--reference", "zero", "--screw-x", "2.0"], "the arm cannot reach that pose"),
        (["collect", "--preset", "smoke", "--out", "{tmp}/d", "--backend", "dask"], "Invalid value for '--backend'"),
        (["collect", "--preset", "smoke", "--out", "{tmp}/d", "--backend", "ray", "--address", "127.0.0.1:9"],
         "--address 127.0.0.1:9: no Ray cluster answers there within 5 s"),
    ],
)
def test_pipeline_commands_reject_bad_input_with_one_line(tmp_path, args, expected):
    (tmp_path / "taken").write_text("keep me")
    (tmp_path / "broken.yaml").write_text("misalignments: [1, 2\n")
    result = runner.invoke(app, [a.format(tmp=tmp_path) for a in args])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected.format(tmp=tmp_path) in lines[0], result.stderr
    assert not (tmp_path / "m").exists() and not (tmp_path / "e").exists()
    assert (tmp_path / "taken").read_text() == "keep me"


def test_fasten_with_scan_and_turn_turns_a_rotated_bit_into_the_head():
    result = runner.invoke(
        app, ["fasten", "--reference", "oracle", "--strategy", "scan-turn", "--dx", "0.004", "--dy", "-0.003", "--dtheta", "0.45"]
    )
    assert result.exit_code == 0, result.output
    assert "turned in place, engaged" in result.output and "success after 2 attempt(s)" in result.output


def test_xy_study_refuses_an_out_that_is_a_file_and_a_random_dataset(tmp_path):
    from forcealign.data import preset

    (tmp_path / "taken").write_text("keep me")
    result = runner.invoke(app, ["xy-study", "--data", str(tmp_path), "--out", str(tmp_path / "taken")])
    assert result.exit_code == 2 and "is a file" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert (tmp_path / "taken").read_text() == "keep me"
    from forcealign.data import PoseSetSpec

    # x-y screw poses drawn at random: no grid of them to stand on.
    random = preset("smoke").model_copy(update={"sampling": "random", "screw_poses": PoseSetSpec(kind="xy", counts=(2, 1, 1))})
    write_fake_dataset(tmp_path / "random", random)  # refused by its spec: the physics of its rows does not matter
    result = runner.invoke(app, ["xy-study", "--data", str(tmp_path / "random"), "--out", str(tmp_path / "s")])
    assert result.exit_code == 2 and "samples its screw poses at random" in result.stderr, result.output
    assert not (tmp_path / "s").exists()
    result = runner.invoke(app, ["xy-study", "--data", str(tmp_path / "random"), "--out", str(tmp_path / "s"), "--task", "xyz"])
    assert result.exit_code == 2 and result.stderr.startswith("error: unknown task 'xyz': not a file; the presets are fixed")
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "s").exists()


def test_fasten_on_a_robot_dry_run_prints_the_status_and_commands_nothing():
    result = runner.invoke(app, ["fasten", "--robot", "memq://", "--station", "--dry-run"])
    assert result.exit_code == 0, result.output
    assert "status on IIWA_STATUS at 200.0 Hz" in result.output and "wrench on WRIST_FT at 200.0 Hz" in result.output
    assert "dry run: commanded nothing (0 commands sent)" in result.output


# The station's arm starts at home, 0.2 m up: seconds of 5 ms cycles before the descent. make test-slow
# runs it; test_robot_lcm fastens through LCM in the default suite.
@pytest.mark.slow
def test_fasten_on_a_rehearsal_station_fastens_through_lcm(tmp_path):
    result = runner.invoke(
        # The estimate (nominal + dx) 0.4 mm off the station's screw (nominal + screw-x): one descent engages
        # (re-aligning through LCM is test_robot_lcm's).
        app, ["fasten", "--robot", "memq://", "--station", "--reference", "oracle", "--dx", "0.0024", "--screw-x", "0.002",
              "--json", str(tmp_path / "t.json")]
    )
    assert result.exit_code == 0, result.output
    assert "success after 1 attempt(s)" in result.output and "control cycles of 5 ms" in result.output
    assert json.loads((tmp_path / "t.json").read_text())["success"] is True


@pytest.mark.parametrize(
    "args, expected",
    [
        (["--robot", "memq://", "--dry-run"], "--robot memq:// is a bus inside this process: add --station"),
        (["--robot", "memq://", "--station", "--remote-station", "--dry-run"], "give one of --station (in this process) or --remote-station"),
        (["--robot", "bogus://x", "--dry-run"], "robot.url = 'bogus://x': an LCM URL starts with one of memq://"),
        (["--robot", "memq://", "--station", "--dry-run", "--set", "robot.tare=foo"], "robot.tare: Input should be 'software' or 'sensor'"),
        (["--robot", "memq://", "--station", "--dry-run", "--set", "robot.status_chanel=X"], "robot.status_chanel: unknown field"),
        (["--robot", "udpm://239.255.76.67:7667?ttl=0", "--reference", "oracle"], "--reference oracle needs the true screw pose"),
        (["--robot", "udpm://239.255.76.67:7667?ttl=0", "--station", "--dry-run"], "--station runs the simulated station in this process"),
        (["--dry-run", "--reference", "zero"], "--dry-run, --station and --remote-station go with --robot URL"),
        (["--robot", "memq://", "--dry-run", "--screw-x", "0.001"], "--screw-x/--screw-y/--screw-theta place the simulated screw"),
        (["--robot", "memq://", "--station", "--dry-run", "--set", "perturbation.sensor.force_noise=0.1"],
         "scenario.perturbation perturbs the simulated cell"),
        (["--robot", "memq://", "--station", "--reference", "zero", "--set", "robot.workspace.x_range=[0.3,0.5]"],
         "is outside the workspace x (0.3, 0.5)"),
    ],
)
def test_robot_problems_are_one_line_and_exit_2(args, expected):
    result = runner.invoke(app, ["fasten", *args])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and expected in lines[0], result.stderr


@pytest.mark.parametrize(
    "args, expected",
    [
        ([], "give --paper-model, --scan-model (or --scan-reference) or both"),
        (["--scan-set", "probe.scan.read_samples=10"], "--scan-set and --scan-strategy-set go with --scan-model or --scan-reference"),
        (["--scan-model", "{tmp}", "--level", "nope"], "--level nope: the levels are realistic, twice"),
        (["--scan-model", "{tmp}", "--perturb", "noise"], "unknown perturbation 'noise'; the perturbations are: wrench-noise"),
        (["--scan-model", "{tmp}", "--paper-trials", "100"], "--paper-trials goes with --paper-model"),
        (["--paper-model", "{tmp}", "--paper-trials", "0"], "--paper-trials 0: a row needs at least 1 trial"),
        (["--scan-model", "{tmp}", "--twice-trials", "-3"], "--twice-trials -3: a row needs at least 1 trial"),
    ],
)
def test_robustness_problems_are_one_line_and_exit_2(tmp_path, args, expected):
    result = runner.invoke(app, ["robustness", "--out", str(tmp_path / "r"), *[a.format(tmp=tmp_path) for a in args]])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and expected in lines[0], result.stderr


@pytest.mark.parametrize(
    "command, expected",
    [
        (["fasten", "--reference", "zero", "--max-attempts", "0"],
         "max_attempts: Input should be greater than or equal to 1 (got 0); valid range: >= 1 and <= 100"),
        (["evaluate", "--model", "{tmp}/m", "--task", "{tmp}/task.yaml", "--out", "{tmp}/e"], "noise.tail_fraction: Input should be less than or equal to 0.5"),
    ],
)
def test_a_validation_error_is_described_against_the_config_that_raised_it(tmp_path, command, expected):
    """A FasteningConfig's or a TaskSpec's field, with its own valid range (not a ScenarioConfig's)."""
    (tmp_path / "task.yaml").write_text("noise: {tail_fraction: 0.9}\n")
    result = runner.invoke(app, [a.format(tmp=tmp_path) for a in command])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and expected in lines[0] and "valid range" in lines[0], result.stderr


def test_a_bad_strategy_override_is_one_line_naming_the_fields():
    result = runner.invoke(app, ["fasten", "--reference", "oracle", "--strategy", "scan-turn", "--strategy-set", "touch_of=true"])
    assert result.exit_code == 2, result.output
    assert "strategy.touch_of: unknown field; valid fields here: name, turn" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
