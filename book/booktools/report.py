"""Markdown tables for the book's pages, shown with ``IPython.display.Markdown``."""

from __future__ import annotations

__all__ = ["markdown_table"]


def _cell(value):
    text = f"{value:.6g}" if isinstance(value, float) else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(rows, headers):
    """A pipe table: ``headers`` is a list of column titles, ``rows`` a list of sequences.

    Raises
    ------
    ValueError
        When a row does not have one entry per header.
    """
    headers = list(headers)
    if not headers:
        raise ValueError("markdown_table needs at least one header")
    lines = ["| " + " | ".join(_cell(h) for h in headers) + " |", "|" + " --- |" * len(headers)]
    for i, row in enumerate(rows):
        row = list(row)
        if len(row) != len(headers):
            raise ValueError(f"row {i} has {len(row)} entries; expected {len(headers)} (one per header)")
        lines.append("| " + " | ".join(_cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"
