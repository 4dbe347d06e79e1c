"""Thesis figures: the registry, saving under the thesis number, and the run manifest.

Every figure the book rebuilds is saved by :func:`show_figure` as ``fig-<number>.png``
(``fig-2-5c.png`` for Fig. 2.5c), and each save appends a record (file, thesis figure,
notebook, time, run id, checksum) to ``manifest.jsonl`` in the figure folder. The book
build (:mod:`booktools.build`) points the folder at its own output through the
environment, then checks the manifest: a figure the run did not write fails the build.

Inside the build the figure is shown as a MyST ``{figure}`` directive carrying the
thesis number and caption from ``data/thesis_figures.json``; in an interactive session
it is displayed inline and saved under ``./figures``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path

from ddfilter_lite import thesis_data

__all__ = [
    "ThesisFigure",
    "FigureRecord",
    "figure_registry",
    "figure_filename",
    "figure_markdown",
    "figure_dir",
    "read_manifest",
    "show_figure",
    "ENV_FIGURE_DIR",
    "ENV_FIGURE_URL",
    "ENV_NOTEBOOK",
    "ENV_RUN_ID",
    "MANIFEST_LOG",
]

ENV_FIGURE_DIR = "DDFILTER_FIGURE_DIR"
ENV_FIGURE_URL = "DDFILTER_FIGURE_URL"  # path from the executed notebook to the figure folder
ENV_NOTEBOOK = "DDFILTER_NOTEBOOK"
ENV_RUN_ID = "DDFILTER_RUN_ID"
MANIFEST_LOG = "manifest.jsonl"
#: Pixels per inch a figure is shown at in a notebook outside the build (the PNG is saved at ``dpi``).
SCREEN_DPI = 100

# a thesis number ("2.5c", "7.14"), or B<chapter>.<n> for a figure drawn for this book ("B5.1")
_NUMBER = re.compile(r"^B?\d+\.\d+[a-z]?$")


@dataclass(frozen=True)
class ThesisFigure:
    """One figure of the thesis: number (``"2.5c"``), page, rebuilding notebook, caption.

    ``note`` is set for a figure drawn for this book that the thesis does not have (it
    says what the figure is drawn from). Such a figure is numbered ``B<chapter>.<n>``
    (``"B5.1"``: the book's first figure of Chapter 5), so its number cannot be taken for a
    thesis figure; Fig. 1.1 keeps its number, which the thesis leaves unused. ``page`` is
    then the thesis page of the section the figure illustrates.
    """

    figure: str
    page: int
    notebook: str | None
    caption: str
    note: str | None = None

    @property
    def source(self):
        """Where the figure comes from, as shown after its number."""
        return self.note or f"thesis p. {self.page}"

    @property
    def file(self):
        return figure_filename(self.figure)

    @property
    def book_only(self):
        """Drawn for this book: the thesis has no figure of that number."""
        return self.note is not None


@dataclass(frozen=True)
class FigureRecord:
    """One line of the figure manifest."""

    file: str
    figure: str
    notebook: str
    written_at: str
    run_id: str
    sha256: str


def figure_filename(number):
    """File name of a figure: ``"2.5c"`` -> ``"fig-2-5c.png"``, ``"B5.1"`` -> ``"fig-b5-1.png"``."""
    if not isinstance(number, str) or not _NUMBER.match(number):
        raise ValueError(f"a thesis figure number looks like '2.5c' or '7.14' (a book figure: 'B5.1'); got {number!r}")
    return "fig-" + number.lower().replace(".", "-") + ".png"


def figure_registry():
    """All thesis figures by number, from ``data/thesis_figures.json``."""
    entries = thesis_data.load("thesis_figures")["figures"]
    out = {e["figure"]: ThesisFigure(e["figure"], int(e["page"]), e["notebook"], e["caption"], e.get("note"))
           for e in entries}
    for number, info in out.items():
        if number.startswith("B") and not info.note:
            raise ValueError(f"figure {number} is numbered as drawn for this book but has no 'note' saying so")
    return out


def figure_dir():
    """Where figures are written: the build's folder, else ``./figures``."""
    return Path(os.environ.get(ENV_FIGURE_DIR, "figures"))


def read_manifest(folder):
    """The records of ``manifest.jsonl`` in ``folder`` (empty list when absent)."""
    path = Path(folder) / MANIFEST_LOG
    if not path.is_file():
        return []
    with open(path, encoding="utf-8") as fh:
        return [FigureRecord(**json.loads(line)) for line in fh if line.strip()]


def _in_build():
    return ENV_FIGURE_DIR in os.environ and ENV_RUN_ID in os.environ


def show_figure(fig, number, *, dpi=150):
    """Save ``fig`` as thesis figure ``number``, record it, and show it with its caption.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    number : str
        Thesis figure number, e.g. ``"2.5c"``; must be in the registry.
    dpi : int, default 150

    Returns
    -------
    FigureRecord
        The manifest record written.
    """
    registry = figure_registry()
    if number not in registry:
        raise KeyError(f"figure {number!r} is not in data/thesis_figures.json; known: {sorted(registry)}")
    info = registry[number]
    folder = figure_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / info.file
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    record = FigureRecord(
        file=info.file,
        figure=number,
        notebook=os.environ.get(ENV_NOTEBOOK, "interactive"),
        written_at=datetime.now(UTC).isoformat(timespec="microseconds"),
        run_id=os.environ.get(ENV_RUN_ID, "interactive"),
        sha256=hashlib.sha256(path.read_bytes()).hexdigest(),
    )
    with open(folder / MANIFEST_LOG, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(asdict(record)) + "\n")
    _display(fig, info, path, dpi)
    return record


def figure_markdown(info, url_prefix):
    """The MyST figure directive showing ``info`` with its thesis number and caption."""
    alt = info.caption.replace("\n", " ")
    return (
        f"```{{figure}} {url_prefix}/{info.file}\n"
        f":name: {info.file[:-4]}\n"
        f":alt: Figure {info.figure}: {alt}\n"
        f":width: 85%\n\n"
        f"**Figure {info.figure}** ({info.source}). {info.caption}\n"
        "```\n"
    )


def _display(fig, info, path, dpi):
    """Show the saved figure: the build's figure directive, else the PNG just written (not drawn again)."""
    import matplotlib.pyplot as plt

    try:
        from IPython import get_ipython
        from IPython.display import Image, Markdown, display
    except ImportError:  # plain Python: the saved file is the output
        plt.close(fig)
        return
    if get_ipython() is None:
        plt.close(fig)
        return
    if _in_build():
        plt.close(fig)
        display(Markdown(figure_markdown(info, os.environ.get(ENV_FIGURE_URL, "../figures"))))
    else:
        plt.close(fig)
        data = Path(path).read_bytes()
        width = int.from_bytes(data[16:20], "big")  # the PNG header's width in pixels, at the saved dpi
        display(Image(data=data, format="png", width=max(1, round(width * SCREEN_DPI / dpi))))
        display(Markdown(f"**Figure {info.figure}** ({info.source}). {info.caption}"))
