"""``reproduce.json``: each stage of a pipeline, what it took and what it was made from.

A rerun reuses a stage whose inputs are unchanged and keeps the compute time of
the run that did the work, so the report's times are the real cost of each stage
however often the reproduction was interrupted.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from forcealign.data.storage import write_text_atomic

STATE_FILE = "reproduce.json"

T = TypeVar("T")


def _plain(value: Any) -> Any:
    return json.loads(json.dumps(value))  # tuples as lists: compared with what was read back


class StageLog:
    def __init__(self, folder: Path, scale: dict[str, Any], file: str = STATE_FILE):
        self.path = folder / file
        stored = json.loads(self.path.read_text()) if self.path.exists() else {}
        if stored and stored.get("scale") != _plain(scale):
            old_name, new_name = stored.get("scale", {}).get("name"), scale.get("name")
            if old_name == new_name:
                changed = sorted(k for k in set(stored["scale"]) | set(_plain(scale))
                                 if stored["scale"].get(k) != _plain(scale).get(k))
                raise ValueError(
                    f"{self.path}: this folder holds a reproduction at an earlier definition of scale {new_name!r} "
                    f"(it differs in {', '.join(changed)}); use another --out folder, or delete this one to start over"
                )
            raise ValueError(
                f"{self.path}: this folder holds a reproduction at scale {old_name!r}, not {new_name!r}; use another --out folder"
            )
        self.scale = _plain(scale)
        self.stages: dict[str, dict[str, Any]] = stored.get("stages", {})

    def unchanged(self, name: str, inputs: Any) -> bool:
        """The stage finished before, from these inputs."""
        entry = self.stages.get(name)
        return entry is not None and entry.get("inputs") == _plain(inputs)

    def run(self, name: str, command: str | None, work: Callable[[], tuple[T, bool]], inputs: Any = None) -> T:
        """``work`` returns its value and whether it did any work (False: everything was on disk)."""
        start = time.perf_counter()
        value, worked = work()
        seconds = time.perf_counter() - start
        previous = self.stages.get(name)
        if worked or previous is None:
            self.stages[name] = {"seconds": seconds, "command": command, "inputs": _plain(inputs), "reused": False}
        else:
            self.stages[name] = {**previous, "reused": True}
        write_text_atomic(self.path, json.dumps({"scale": self.scale, "stages": self.stages}, indent=2) + "\n")
        return value
