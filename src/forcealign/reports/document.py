"""A generated block inside a hand-written Markdown page: the robustness table that
``forcealign robustness --update PAGE`` rewrites. Light (no pipeline imports), so the
command can check a page before anything runs."""

from __future__ import annotations

from pathlib import Path

TABLE_BEGIN, TABLE_END = "<!-- robustness table: forcealign robustness --update -->", "<!-- end of robustness table -->"


def check_document(path: Path) -> str:
    """``path``'s text, refused (ValueError) unless it holds exactly one table block to rewrite."""
    if not path.is_file():
        raise ValueError(f"--update {path}: no such file")
    text = path.read_text()
    if text.count(TABLE_BEGIN) != 1 or text.count(TABLE_END) != 1 or text.index(TABLE_BEGIN) > text.index(TABLE_END):
        raise ValueError(f"--update {path}: needs one block from the line {TABLE_BEGIN!r} to the line {TABLE_END!r}")
    return text


def with_table(text: str, table: str) -> str:
    """``text`` with its block's contents replaced by ``table``."""
    head, rest = text.split(TABLE_BEGIN)
    _, tail = rest.split(TABLE_END)
    return f"{head}{TABLE_BEGIN}\n{table}{TABLE_END}{tail}"
