"""Markdown tables for the book's pages, shown with ``IPython.display.Markdown``, and the mean +- error text."""

from __future__ import annotations

__all__ = ["markdown_table", "mean_pm"]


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


def mean_pm(values, k=2, digits=4, *, spread="se"):
    """``"mean +- k * error"`` of the finite ``values``, e.g. ``"0.7981 +- 0.0042"``.

    ``spread`` is ``"se"`` (standard error of the mean, the default) or ``"sd"`` (standard
    deviation of the values); computed by :func:`ddfilter_lite.comparison.paired.mean_with_error`.
    """
    from ddfilter_lite.comparison.paired import mean_with_error

    if spread not in ("se", "sd"):
        raise ValueError(f"spread must be 'se' or 'sd'; got {spread!r}")
    st = mean_with_error(values)
    return f"{st['mean']:.{digits}f} +- {k * st[spread]:.{digits}f}"
