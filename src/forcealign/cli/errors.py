"""One-line, actionable messages for bad input, instead of tracebacks.

Every command is wrapped in :func:`one_line_errors`: a pydantic ``ValidationError`` is
described against the config class that raised it (its field path, the bad value and
the valid range), a :class:`forcealign.errors.ForcealignError` (any package's error a
user can act on) and a ``ValueError`` or missing file are printed as they are, each as
one ``error:`` line with the exit status the error carries (2 for bad input).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from functools import wraps
from typing import Any, ParamSpec, TypeVar

import annotated_types
import typer
from pydantic import BaseModel, ValidationError

from forcealign.errors import ForcealignError, RunError

_BOUNDS = (
    (annotated_types.Gt, "> {}"),
    (annotated_types.Ge, ">= {}"),
    (annotated_types.Lt, "< {}"),
    (annotated_types.Le, "<= {}"),
)
# How a config's fields are spelled on the command line, where it is not the field path
# itself (--set robot.FIELD=VALUE, --strategy-set FIELD=VALUE).
PREFIXES = {"RobotConfig": "robot", "PaperConfig": "strategy", "ScanTurnConfig": "strategy"}


class UsageError(ForcealignError):
    """Bad input from the user: printed as one line, exit status 2."""


class RunFailed(RunError):
    """Good input whose run broke (a solver failure): printed as one line, exit status 1."""


def check_probe(ok: bool, error: str, what: str) -> None:
    """A probe that failed: unreachable (bad input, exit 2) or a broken simulation (exit 1)."""
    if ok:
        return
    if error.startswith("IkFailure"):
        raise UsageError(f"{what}: the arm cannot reach that pose ({error})")
    raise RunFailed(f"{what}: the simulation failed ({error})")


P = ParamSpec("P")
R = TypeVar("R")


def one_line_errors(command: Callable[P, R]) -> Callable[P, R]:
    """Bad input ends in one 'error:' line and exit status 2 (a broken run: 1), never a traceback."""

    @wraps(command)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return command(*args, **kwargs)
        except ValidationError as exc:
            message, status = describe_validation_error(exc), 2
        except ForcealignError as exc:
            message, status = str(exc), exc.exit_status
        except (ValueError, FileNotFoundError) as exc:
            message, status = str(exc), 2
        # One line whatever the message: a list of problems is joined, not broken over lines.
        typer.echo(f"error: {'; '.join(part.strip() for part in message.splitlines() if part.strip())}", err=True)
        raise typer.Exit(status)

    return wrapper


def describe_validation_error(exc: ValidationError) -> str:
    """The first problem, with its dotted field path, the bad value and what is valid,
    against the config class that raised it (found by the error's title)."""
    model = _config_class(exc.title)
    prefix = PREFIXES.get(exc.title, "")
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


def _config_class(name: str) -> type[BaseModel] | None:
    """forcealign's pydantic model called ``name``: it raised the error, so it is imported."""
    pending: list[type[Any]] = [BaseModel]
    while pending:
        cls = pending.pop()
        if cls.__name__ == name and cls.__module__.startswith("forcealign."):
            return cls
        pending.extend(cls.__subclasses__())
    return None


def _model_at(model: type[BaseModel] | None, loc: list[str]) -> type[BaseModel] | None:
    current = model
    for part in loc:
        if current is None or part not in current.model_fields:
            return None
        annotation = current.model_fields[part].annotation
        current = annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None
    return current


def _valid_range(model: type[BaseModel] | None, loc: list[str]) -> str:
    parent = _model_at(model, loc[:-1])
    if parent is None or not loc or loc[-1] not in parent.model_fields:
        return ""
    field = parent.model_fields[loc[-1]]
    bounds = [template.format(getattr(m, kind.__name__.lower())) for m in field.metadata for kind, template in _BOUNDS if isinstance(m, kind)]
    unit = f" {re.split('[,;]', field.description)[0]}" if field.description else ""
    return " and ".join(bounds) + unit if bounds else ""
