"""A generated block inside a hand-written Markdown page: the robustness table that
``forcealign robustness --update PAGE`` rewrites. Light (no pipeline imports), so the
command can check a page before anything runs."""

from __future__ import annotations

from pathlib import Path

TABLE_BEGIN, TABLE_END = "<!-- robustness table: forcealign robustness --update -->", "<!-- end of robustness table -->"


def _marker_lines(lines: list[str]) -> tuple[list[int], list[int]]:
    """Where the block's markers stand as lines of their own (a marker quoted inside a sentence is not one)."""
    stripped = [line.strip() for line in lines]
    return ([i for i, line in enumerate(stripped) if line == TABLE_BEGIN],
            [i for i, line in enumerate(stripped) if line == TABLE_END])


def check_document(path: Path) -> str:
    """``path``'s text, refused (ValueError) unless it holds exactly one table block to rewrite."""
    if not path.is_file():
        raise ValueError(f"--update {path}: no such file")
    text = path.read_text()
    begins, ends = _marker_lines(text.splitlines())
    if len(begins) != 1 or len(ends) != 1 or begins[0] > ends[0]:
        raise ValueError(f"--update {path}: needs one block from the line {TABLE_BEGIN!r} to the line {TABLE_END!r}")
    return text


def with_table(text: str, table: str) -> str:
    """``text`` (checked by :func:`check_document`) with its block's contents replaced by ``table``."""
    lines = text.splitlines(keepends=True)
    (begin,), (end,) = _marker_lines(lines)
    return "".join([*lines[: begin + 1], table, *lines[end:]])
