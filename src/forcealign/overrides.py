"""Dotted ``section.field=value`` overrides and YAML mappings, shared by every typed config.

Values are parsed as YAML, so ``--set probe.stop_when_settled=false`` gives a bool
and ``--set controller.translational_stiffness=[400,400,900]`` a list.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line: what is wrong and where (line and column, 1-based)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{problem} at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else problem


def read_mapping(path: str | Path, what: str) -> dict[str, Any]:
    try:
        loaded = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({_yaml_problem(exc)}); a {what} file is a YAML mapping") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read the {what} file ({exc.strerror if isinstance(exc, OSError) else exc})") from None
    if loaded is None:
        return {}
    if not isinstance(loaded, dict):
        raise ValueError(f"{path}: a {what} file must be a YAML mapping, got {type(loaded).__name__}")
    return loaded


def merge(base: dict[str, Any], patch: dict[str, Any]) -> dict[str, Any]:
    """A new mapping: ``patch`` laid over ``base``, section by section; neither is changed."""
    merged = dict(base)
    for key, value in patch.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def apply_dotted(data: dict[str, Any], overrides: list[str], example: str) -> dict[str, Any]:
    """``data`` with each ``a.b.c=value`` applied; ``example`` shows the form in the error."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        parts = key.strip().split(".")
        if not sep or not all(parts):
            raise ValueError(f"override {item!r} must look like section.field=value, e.g. {example}")
        patch: dict[str, Any] = {}
        node = patch
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        try:
            node[parts[-1]] = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ValueError(f"override {item!r}: the value is not valid YAML ({_yaml_problem(exc)})") from None
        for depth in range(1, len(parts)):
            value = _lookup(data, parts[:depth])
            if value is not None and not isinstance(value, dict):
                raise ValueError(f"override {item!r}: {'.'.join(parts[:depth])} is a value, not a section")
        data = merge(data, patch)
    return data


def _lookup(data: dict[str, Any], parts: list[str]) -> Any:
    node: Any = data
    for part in parts:
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def split_prefixed(overrides: list[str], prefix: str) -> tuple[list[str], list[str]]:
    """The overrides that start with ``prefix`` (with it removed) and the others, each in order:
    ``--set robot.max_force=15 --set probe.standoff=0.004`` holds a robot's and a scenario's."""
    prefixed = [item.removeprefix(prefix) for item in overrides if item.startswith(prefix)]
    return prefixed, [item for item in overrides if not item.startswith(prefix)]
