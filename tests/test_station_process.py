"""The robot path across processes, on the wall clock: ``forcealign station`` (the simulated
driver and F/T sensor) and the controller as separate processes over ``udpm://``, inside a
network namespace each test makes (``unshare -n``, lo up, multicast routed to lo only).

On a real-time bus the command cycle runs in a thread of its own, so what the caller
computes between two primitives does not hold up a command; a station that dies, goes
quiet or comes back is met by the watchdog, and nothing resumes by itself. The station's
contact steps take up to about 50 ms of computing on a 2-core machine, so trials that
reach contact run at ``robot.realtime_rate=0.25`` (a 20 ms driver period of wall time),
and so do the tests in free space, for headroom on a loaded machine.
"""

from __future__ import annotations

import json

import pytest

from rehearsal import results
from test_data_helpers import run_without_network

# The controller in the namespace: connect, hold in free space, compute for 0.4 s between two
# primitives, then kill the station (the watchdog) and start another (no resuming).
CYCLE_SCRIPT = """
import time
from rehearsal import URL, emit, station
from forcealign.control.trajectory import PoseTrajectory
from forcealign.robot.config import RobotConfig
from forcealign.robot.lcm import RobotFault
from forcealign.robot.process import RobotProcess
from forcealign.scenario import ScenarioConfig

config = RobotConfig(url=URL, realtime_rate=0.25)
first = station("--set", "robot.realtime_rate=0.25")
robot = RobotProcess(ScenarioConfig(), config)
robot.connect()
X_WT = robot.tip_pose()
robot.start(PoseTrajectory(X_WT, start_time=robot.time).then_hold(5.0))
robot.advance_to(robot.time + 0.1)
health = robot.health
sent, heard, t0 = health["command"].valid, health["status"].valid, robot.time
began = time.perf_counter()
spins = 0
while time.perf_counter() - began < 0.4:  # pure Python: the GIL is this thread's but for the switch interval
    spins += 1
computed_s = time.perf_counter() - began
health = robot.health
during, statuses = health["command"].valid - sent, health["status"].valid - heard
robot_s = robot.time - t0
stats = robot.stats.summary()
first.kill()
killed = time.monotonic()
try:
    robot.advance_to(robot.time + 1.0)
    fault = ""
except RobotFault as exc:
    fault = str(exc)
noticed_s = time.monotonic() - killed
sent_at_fault = robot.health["command"].valid
second = station("--set", "robot.realtime_rate=0.25", "--report", "second.json")
time.sleep(0.5)
resumed = robot.health["command"].valid - sent_at_fault
robot.disconnect()
second.stop()
emit(computed_s=computed_s, during=during, statuses=statuses, robot_s=robot_s, stats=stats, fault=fault, noticed_s=noticed_s,
     resumed=resumed, second=open("second.json").read())
"""


def test_the_command_cycle_runs_on_while_the_caller_computes_and_stops_when_the_station_dies(tmp_path):
    done = run_without_network(f"import os; os.chdir({str(tmp_path)!r})\n" + CYCLE_SCRIPT, timeout_s=240, multicast=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    found = results(done.stdout)
    # 0.4 s of the caller's computing: the cycle answered the statuses meanwhile (one per 5 ms;
    # one that arrives while the last is being answered is skipped for the newer), the robot's
    # clock kept pace, and no gap between two commands came near the watchdog's 3 periods. (A
    # cycle in the caller's thread would have answered none.) Figures on a loaded 2-core
    # machine: p99 up to 10 ms, so only the watchdog bounds the gaps here.
    wall_period = 0.005 / 0.25
    assert found["computed_s"] >= 0.4
    assert found["statuses"] >= 0.5 * found["computed_s"] / wall_period, found
    assert found["during"] >= 0.9 * found["statuses"], found
    assert found["robot_s"] == pytest.approx(0.25 * found["computed_s"], abs=0.03)
    assert found["stats"]["compute_between_max_s"] < 3.5 * wall_period, found["stats"]
    # The station killed: the watchdog stops the robot within its 3 periods (70 ms of wall time here).
    assert "no valid lcmt_iiwa_status on IIWA_STATUS for 3 periods of 5 ms" in found["fault"], found["fault"]
    assert found["noticed_s"] < 0.5
    # A station started again: statuses arrive, and not one command answers them.
    assert found["resumed"] == 0
    second = json.loads(found["second"])
    assert second["commands"] == 0 and second["periods"] > 20, second


# Both processes from the command line, each fault as a user meets it.
CLI_SCRIPT = """
import os, sys, time
from rehearsal import URL, Command, emit, station

case, rate = sys.argv[1], sys.argv[2]
station_args = {"stall-wrench": ["--stall-wrench-after", "0.5"], "delay": ["--status-delay-periods", "2"]}.get(case, [])
fasten_args = {"scan-turn": ["--strategy", "scan-turn", "--dx", "0.003", "--dy", "-0.002", "--dtheta", "0.35"]}.get(
    case, ["--dx", "0.002", "--dy", "-0.001", "--dtheta", "0.05"])
remote = station("--set", f"robot.realtime_rate={rate}", "--report", "station.json", *station_args)
# Fastening trials give the controller 6 periods of patience: 120 ms of wall time at 0.25, over the
# station's own contact steps (up to about 110 ms on a loaded 2-core machine); the faults keep the default 3.
patience = [] if case in ("kill-station", "stall-wrench") else ["--set", "robot.watchdog_periods=6"]
controller = Command("fasten", "--robot", URL, "--remote-station", "--reference", "oracle", "--set", f"robot.realtime_rate={rate}",
                     *patience, "--json", "trial.json", *fasten_args)
running_at_kill = None
if case == "kill-station":
    remote.wait_for("first command", 60.0)
    time.sleep(1.0)  # the move towards the head
    running_at_kill = controller.process.poll() is None
    remote.kill()
status = controller.finish()
if case != "kill-station":
    time.sleep(0.2)
    remote.stop()
emit(status=status, output=controller.output, station=remote.output, running_at_kill=running_at_kill,
     report=open("station.json").read() if os.path.exists("station.json") else None,
     trial=open("trial.json").read() if os.path.exists("trial.json") else None, leftovers=sorted(os.listdir(".")))
"""


def _cli(tmp_path, case: str, rate: str, timeout_s: float) -> dict:
    script = f"import os, sys; os.chdir({str(tmp_path)!r}); sys.argv = ['rehearsal', {case!r}, {rate!r}]\n" + CLI_SCRIPT
    done = run_without_network(script, timeout_s=timeout_s, multicast=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return results(done.stdout)


@pytest.mark.parametrize("case", ["kill-station", "stall-wrench"])
def test_a_station_that_dies_or_goes_quiet_stops_the_controller_in_one_line_with_nothing_half_written(tmp_path, case):
    found = _cli(tmp_path, case, "0.25", timeout_s=240)
    assert found["status"] == 1, found["output"]
    last = found["output"].strip().splitlines()[-1]
    expected = {"kill-station": "no valid lcmt_iiwa_status on IIWA_STATUS for 3 periods of 5 ms",
                "stall-wrench": "no valid lcmt_force_torque on WRIST_FT for 30 ms"}[case]
    assert last.startswith("error: robot stopped: ") and expected in last, found["output"]
    assert "Traceback" not in found["output"]
    # The trial's record is written whole or not at all.
    assert found["trial"] is None and not [name for name in found["leftovers"] if name.startswith("trial")], found["leftovers"]
    if case == "kill-station":  # the controller was still fastening when the station went
        assert found["running_at_kill"], found["output"]
    if case == "stall-wrench":  # the controller stopped after the stall, and the driver then braked the arm
        report = json.loads(found["report"])
        assert report["first_command_at"] + 0.5 <= report["braked_at"] < report["first_command_at"] + 1.0, report


@pytest.mark.slow
@pytest.mark.parametrize("case", ["paper", "scan-turn", "delay"])
def test_station_and_controller_as_two_processes_fasten_on_the_wall_clock(tmp_path, case):
    found = _cli(tmp_path, case, "0.25", timeout_s=900)
    assert found["status"] == 0, found["output"] + "\n" + found["station"]
    trial = json.loads(found["trial"])
    assert trial["success"] and trial["peak_force"] < 40.0, found["output"]
    report = json.loads(found["report"])
    # The driver saw every status answered in time until the controller let go at the end.
    assert report["braked_at"] - report["first_command_at"] >= trial["sim_time"] - 1.0, found["station"]
    assert report["most_unanswered"] <= 2, found["station"]
    assert report["max_joint_speed"] < 1.0, found["station"]  # rad/s: no run-away, with statuses 10 ms late too


# A controller killed, or interrupted with Ctrl-C (SIGINT to its process group, which it catches
# and then lingers in, as a program tidying up would), in the middle of a 5 s advance_to: its
# robot's child process must stop commanding at once, not when the advance_to ends.
CALLER_SCRIPT = """
import time
from rehearsal import URL
from forcealign.control.trajectory import PoseTrajectory
from forcealign.robot.config import RobotConfig
from forcealign.robot.process import RobotProcess
from forcealign.scenario import ScenarioConfig

robot = RobotProcess(ScenarioConfig(), RobotConfig(url=URL, realtime_rate=0.25))
robot.connect()
robot.start(PoseTrajectory(robot.tip_pose(), start_time=robot.time).then_hold(10.0))
print("holding", flush=True)
try:
    robot.advance_to(robot.time + 5.0)
except KeyboardInterrupt:
    time.sleep(3.0)
"""

ORPHAN_SCRIPT = """
import os, signal, subprocess, sys, time
from rehearsal import emit, station

remote = station("--set", "robot.realtime_rate=0.25", "--report", "station.json")
caller = subprocess.Popen([sys.executable, "-c", CALLER_SCRIPT], stdout=subprocess.PIPE, text=True, start_new_session=True)
holding = caller.stdout.readline().strip()
time.sleep(1.0)
stopped = time.monotonic()
if HOW == "kill":
    caller.kill()
else:
    os.killpg(caller.pid, signal.SIGINT)
remote.wait_for("station: braked", 10.0)
braked_after = time.monotonic() - stopped
caller.wait()
remote.stop()
emit(holding=holding, braked_after=braked_after, report=open("station.json").read())
"""


@pytest.mark.parametrize("how", ["kill", "interrupt"])
def test_a_robot_whose_controller_is_killed_or_interrupted_stops_commanding_at_once(tmp_path, how):
    script = f"import os; os.chdir({str(tmp_path)!r}); CALLER_SCRIPT = {CALLER_SCRIPT!r}; HOW = {how!r}\n" + ORPHAN_SCRIPT
    done = run_without_network(script, timeout_s=240, multicast=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    found = results(done.stdout)
    assert found["holding"] == "holding", found
    report = json.loads(found["report"])
    # The driver saw the statuses go unanswered within a fraction of a second (4 periods are 80 ms of
    # wall time here); left commanding, the child would have gone on until the advance_to ended, or
    # until its interrupted caller exited 3 s later.
    assert "statuses went unanswered" in report["braked_why"], report
    assert found["braked_after"] < 1.0, found
