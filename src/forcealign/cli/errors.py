"""One-line, actionable messages for bad input, instead of tracebacks."""

from __future__ import annotations

import re

import annotated_types
from pydantic import BaseModel, ValidationError

_BOUNDS = (
    (annotated_types.Gt, "> {}"),
    (annotated_types.Ge, ">= {}"),
    (annotated_types.Lt, "< {}"),
    (annotated_types.Le, "<= {}"),
)


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class RunFailed(Exception):
    """Good input whose run broke (a solver failure): printed as one line, exit status 1."""


def check_probe(ok: bool, error: str, what: str) -> None:
    """A probe that failed: unreachable (bad input, exit 2) or a broken simulation (exit 1)."""
    if ok:
        return
    if error.startswith("IkFailure"):
        raise UsageError(f"{what}: the arm cannot reach that pose ({error})")
    raise RunFailed(f"{what}: the simulation failed ({error})")


def describe_validation_error(exc: ValidationError, model: type[BaseModel], prefix: str = "") -> str:
    """The first problem, with its dotted field path, the bad value and what is valid."""
    error = exc.errors()[0]
    loc = [str(part) for part in error["loc"]]
    path = ".".join(([prefix] if prefix else []) + loc) or prefix or "config"
    if error["type"] == "extra_forbidden":
        parent = _model_at(model, loc[:-1])
        valid = ", ".join(parent.model_fields) if parent is not None else "see the documentation"
        return f"{path}: unknown field; valid fields here: {valid}"
    message = error["msg"].removeprefix("Value error, ")
    valid = _valid_range(model, loc)
    got = f" (got {error['input']!r})" if "input" in error and not isinstance(error["input"], dict) else ""
    text = message if message.startswith(path) else f"{path}: {message}"
    return f"{text}{got}" + (f"; valid range: {valid}" if valid else "")


def _model_at(model: type[BaseModel], loc: list[str]) -> type[BaseModel] | None:
    current: type[BaseModel] | None = model
    for part in loc:
        if current is None or part not in current.model_fields:
            return None
        annotation = current.model_fields[part].annotation
        current = annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None
    return current


def _valid_range(model: type[BaseModel], loc: list[str]) -> str:
    parent = _model_at(model, loc[:-1])
    if parent is None or not loc or loc[-1] not in parent.model_fields:
        return ""
    field = parent.model_fields[loc[-1]]
    bounds = [template.format(getattr(m, kind.__name__.lower())) for m in field.metadata for kind, template in _BOUNDS if isinstance(m, kind)]
    unit = f" {re.split('[,;]', field.description)[0]}" if field.description else ""
    return " and ".join(bounds) + unit if bounds else ""
