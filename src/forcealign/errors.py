"""The base of every error forcealign raises for a cause its user can act on.

A bad spec or config, a folder that cannot be resumed, a model that does not fit the
data, a robot that cannot start or that stopped: each package's errors derive from
:class:`ForcealignError`, so the CLI turns any of them into one line and an exit status
(2: the input or setup is wrong; 1: a good run broke) without knowing each package.
"""

from __future__ import annotations

from typing import ClassVar


class ForcealignError(Exception):
    exit_status: ClassVar[int] = 2  # the input or the setup is wrong


class RunError(ForcealignError):
    """Good input whose run broke (a solver failure, a robot that stopped)."""

    exit_status: ClassVar[int] = 1
