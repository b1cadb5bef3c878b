"""What the two-process robot tests run inside their network namespace: forcealign commands
as processes of their own on one udpm:// bus, their output read as it comes."""

from __future__ import annotations

import atexit
import json
import signal
import subprocess
import sys
import threading
import time

# ttl=0: multicast never leaves the host, and inside the test's namespace only lo exists.
URL = "udpm://239.255.76.67:7667?ttl=0"
FORCEALIGN = [sys.executable, "-c", "from forcealign.cli.main import main; main()"]
# s of station time after which a station stops by itself: none outlives a test that failed.
STATION_DURATION = "600"
_RUNNING: list[subprocess.Popen] = []


@atexit.register
def _kill_leftovers() -> None:
    """Whatever a failing script left running goes with it."""
    for process in _RUNNING:
        if process.poll() is None:
            process.kill()


class Command:
    """``forcealign ARGS`` in a process of its own; stdout and stderr together, line by line."""

    def __init__(self, *args: str):
        self.process = subprocess.Popen([*FORCEALIGN, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        _RUNNING.append(self.process)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float) -> str:
        """The first line holding ``text``, waiting up to ``timeout`` s for it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if text in line:
                    return line
            if self.process.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.01)
        raise AssertionError(f"no line with {text!r} within {timeout} s; the output:\n" + "\n".join(self.lines))

    def finish(self, timeout: float = 600.0) -> int:
        """Wait for the process to end by itself; its exit status."""
        status = self.process.wait(timeout)
        self._reader.join(5.0)
        return status

    def stop(self, timeout: float = 30.0) -> int:
        """SIGTERM (a station prints its summary and stops), then its exit status."""
        self.process.send_signal(signal.SIGTERM)
        return self.finish(timeout)

    def kill(self) -> None:
        """SIGKILL: gone at once, nothing printed or written on the way out."""
        self.process.kill()
        self.finish()

    @property
    def output(self) -> str:
        return "\n".join(self.lines)


def station(*args: str) -> Command:
    """A station on :data:`URL`, once it publishes."""
    command = Command("station", "--robot", URL, "--duration", STATION_DURATION, *args)
    command.wait_for("station: on ", 120.0)
    return command


def emit(**results: object) -> None:
    """The script's results, on the last line of its stdout, for the test outside the namespace."""
    print("RESULTS " + json.dumps(results))


def results(stdout: str) -> dict:
    lines = [line for line in stdout.splitlines() if line.startswith("RESULTS ")]
    if not lines:
        raise AssertionError(f"the script printed no results; its output:\n{stdout}")
    return json.loads(lines[-1].removeprefix("RESULTS "))
