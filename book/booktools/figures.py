"""Thesis figures: the registry, saving under the thesis number, and the run manifest.

Every figure the book rebuilds is saved by :func:`show_figure` as ``fig-<number>.png``
(``fig-2-5c.png`` for Fig. 2.5c), and each save appends a record (file, thesis figure,
notebook, time, run id, checksum) to ``manifest.jsonl`` in the figure folder. The book
build (:mod:`booktools.build`) points the folder at its own output through the
environment, then checks the manifest: a figure the run did not write fails the build.

Inside the build the figure is shown as a MyST ``{figure}`` directive carrying the
thesis number and caption from ``data/thesis_figures.json``, at the full width of the
text column; in an interactive session it is displayed inline and saved under ``./figures``.

Before saving, :func:`show_figure` checks the figure with :func:`lint_figure` (every axis
with a scale labelled, every legend entry with a visible mark that stands for something
drawn in view, maths as mathtext rather than 'x-hat' or '^2', text at least
:data:`MIN_TEXT_PX` pixels tall at the column's width) and the saved PNG with
:func:`lint_resolution` (at least :data:`RESOLUTION` pixels per displayed pixel); a
problem raises :class:`FigureLintError`, which fails the build. A registry entry with
``"kind": "diagram"`` (a scheme of boxes and arrows) is exempt from the label check.
"""

from __future__ import annotations

import hashlib
import json
import math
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
    "lint_figure",
    "lint_resolution",
    "FigureLintError",
    "COLUMN_PX",
    "WIDEST_PX",
    "MIN_TEXT_PX",
    "RESOLUTION",
    "png_width",
    "ENV_FIGURE_DIR",
    "ENV_FIGURE_URL",
    "ENV_NOTEBOOK",
    "ENV_RUN_ID",
    "ENV_FIGURES_UNDRAWN",
    "MANIFEST_LOG",
]

ENV_FIGURE_DIR = "DDFILTER_FIGURE_DIR"
ENV_FIGURE_URL = "DDFILTER_FIGURE_URL"  # path from the executed notebook to the figure folder
ENV_NOTEBOOK = "DDFILTER_NOTEBOOK"
ENV_RUN_ID = "DDFILTER_RUN_ID"
#: Set to "1" by a run that compares only a page's numbers and verdicts (the cross-kernel check,
#: :mod:`booktools.crosskernel`): :func:`show_figure` then builds nothing further from the figure (no lint, no
#: PNG, no record) and closes it. The figure itself is still made, so a cell that fails making it still fails.
ENV_FIGURES_UNDRAWN = "DDFILTER_FIGURES_UNDRAWN"
MANIFEST_LOG = "manifest.jsonl"
#: Pixels per inch a figure is shown at in a notebook outside the build (the PNG is saved at ``dpi``).
SCREEN_DPI = 100
#: CSS width in pixels at which a figure is shown in a 1280 px wide window: every figure fills the text
#: column (:func:`figure_markdown`), measured in Chromium on a page of the book's theme (sphinx-book-theme
#: 1.3: 672 px at 1280, 774 at 1600, 352 at 400). :func:`lint_figure` sizes the text at this width.
COLUMN_PX = 672
#: The widest a figure is shown (a 1600 px window and up, where the theme stops widening the column):
#: :func:`lint_resolution` asks for :data:`RESOLUTION` saved pixels per CSS pixel at this width.
WIDEST_PX = 800
#: The smallest text, in CSS pixels on screen at :data:`COLUMN_PX`, that :func:`lint_figure` accepts.
MIN_TEXT_PX = 9.0
#: Saved pixels per displayed CSS pixel (2: sharp on a high-density screen and when zoomed to 200 %).
RESOLUTION = 2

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
    kind: str = "plot"

    @property
    def source(self):
        """Where the figure comes from, as shown after its number."""
        return self.note or f"thesis p. {self.page}"

    @property
    def file(self):
        return figure_filename(self.figure)

    @property
    def diagram(self):
        """A scheme of boxes, nodes and arrows (``"kind": "diagram"``): its axes carry no scale to label."""
        return self.kind == "diagram"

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
    out = {e["figure"]: ThesisFigure(e["figure"], int(e["page"]), e["notebook"], e["caption"], e.get("note"),
                                     e.get("kind", "plot"))
           for e in entries}
    for number, info in out.items():
        if number.startswith("B") and not info.note:
            raise ValueError(f"figure {number} is numbered as drawn for this book but has no 'note' saying so")
        if info.kind not in ("plot", "diagram"):
            raise ValueError(f"figure {number}: kind must be 'plot' or 'diagram'; got {info.kind!r}")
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


# -- the figure lint --------------------------------------------------------------------------

class FigureLintError(ValueError):
    """A figure that would not teach: a problem found by :func:`lint_figure` or :func:`lint_resolution`."""


# maths typed as plain text, looked for outside $...$ (matplotlib's mathtext)
_ASCII_MATHS = [
    (re.compile(r"\b[A-Za-z]+[_-]hat\b"), "a hat written as a word ('x-hat', 'S_hat'): use $\\hat{x}$"),
    (re.compile(r"\b[A-Z]hat"), "a hat written as a word ('Qhat'): use $\\hat{Q}$"),
    (re.compile(r"\b(?!(?:that|what|chat)\b)[a-z]hat\b"), "a hat written as a word ('xhat'): use $\\hat{x}$"),
    (re.compile(r"\^"), "a power or superscript with '^' ('^2', 'A^[1]'): use $Q^2$, $A^{[1]}$"),
    (re.compile(r"\b[A-Za-z]+_(?:\{|[A-Za-z0-9])"), "a subscript with '_' ('theta_0', 'N_ID'): use $\\theta_0$"),
    (re.compile(r"\b(?:theta|sigma|rho|tau|epsilon|eps|lambda|Sigma|Delta)\b"),
     "a Greek letter spelled out: use $\\theta$, $\\sigma$, ..."),
    (re.compile(r"\+-"), "'+-': use $\\pm$"),
    (re.compile(r"\|\|"), "a norm written '||A||': use $\\|A\\|$"),
    (re.compile(r"\bsqrt\("), "'sqrt(': use $\\sqrt{n}$"),
]
_MATH = re.compile(r"(?<!\\)\$.*?(?<!\\)\$")
_NO_MARKER = (None, "None", "none", "", " ")
_NO_LINE = ("None", "none", "", " ")


def _visible_rgba(color, alpha=None):
    """True when ``color`` (with the artist's ``alpha``) leaves a mark on a white background."""
    from matplotlib.colors import to_rgba

    r, g, b, a = to_rgba(color)
    a *= 1.0 if alpha is None else alpha
    return a > 0.05 and min(r, g, b) < 0.95


def _handle_visible(handle):
    """Whether a legend's own handle (the mark drawn in the legend box) can be seen."""
    import numpy as np
    from matplotlib.collections import Collection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    if not handle.get_visible() or handle.get_alpha() == 0:
        return False
    alpha = handle.get_alpha()
    if isinstance(handle, Line2D):
        line = (handle.get_linestyle() not in _NO_LINE and handle.get_linewidth() > 0
                and _visible_rgba(handle.get_color(), alpha))
        marker = (handle.get_marker() not in _NO_MARKER and handle.get_markersize() > 0
                  and (_visible_rgba(handle.get_markerfacecolor(), alpha)
                       or (handle.get_markeredgewidth() > 0 and _visible_rgba(handle.get_markeredgecolor(), alpha))))
        return bool(line or marker)
    if isinstance(handle, Patch):
        face = handle.get_fill() and _visible_rgba(handle.get_facecolor())
        edge = handle.get_linewidth() > 0 and _visible_rgba(handle.get_edgecolor())
        return bool(face or edge)
    if isinstance(handle, Collection):
        sizes = handle.get_sizes() if hasattr(handle, "get_sizes") else np.array([1.0])
        if len(sizes) and not np.any(np.asarray(sizes) > 0):
            return False
        face = any(_visible_rgba(c) for c in handle.get_facecolors())
        widths = np.asarray(handle.get_linewidths(), dtype=float)
        edge = widths.size and np.any(widths > 0) and any(_visible_rgba(c) for c in handle.get_edgecolors())
        return bool(face or edge)
    return True


def _overlaps(box, ax_box, tol=1.0):
    import numpy as np

    if not np.all(np.isfinite([box.x0, box.x1, box.y0, box.y1])):
        return False
    return (box.x1 >= ax_box.x0 - tol and box.x0 <= ax_box.x1 + tol
            and box.y1 >= ax_box.y0 - tol and box.y0 <= ax_box.y1 + tol)


def _drawn_in_view(artist, ax, renderer):
    """Whether ``artist`` (drawn on ``ax``) leaves a mark inside the axes: visible, with data in the view."""
    import numpy as np
    from matplotlib.collections import Collection, PathCollection
    from matplotlib.container import Container
    from matplotlib.lines import Line2D
    from matplotlib.transforms import Bbox

    if isinstance(artist, Container):
        return any(_drawn_in_view(child, ax, renderer) for child in artist.get_children() if child is not None)
    if not artist.get_visible() or artist.get_alpha() == 0:
        return False
    if isinstance(artist, Line2D):
        xy = np.asarray(artist.get_xydata(), dtype=float)
        xy = xy[np.all(np.isfinite(xy), axis=1)] if xy.size else xy.reshape(0, 2)
        if not len(xy):
            return False
        pts = artist.get_transform().transform(xy)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if not len(pts):
            return False
        return _overlaps(Bbox([pts.min(axis=0), pts.max(axis=0)]), ax.bbox)
    if isinstance(artist, Collection):
        if isinstance(artist, PathCollection):  # a scatter: markers at the offsets
            sizes = artist.get_sizes()
            if len(sizes) and not np.any(np.asarray(sizes) > 0):
                return False
            pts = np.asarray(artist.get_offsets(), dtype=float)
            transform = artist.get_offset_transform()
        else:  # lines, polygons: their vertices
            paths = [path.vertices for path in artist.get_paths() if len(path.vertices)]
            if not paths:
                return False
            pts, transform = np.concatenate(paths), artist.get_transform()
        pts = pts[np.all(np.isfinite(pts), axis=1)] if pts.size else pts.reshape(0, 2)
        if not len(pts):
            return False
        pts = transform.transform(pts)
        return _overlaps(Bbox([pts.min(axis=0), pts.max(axis=0)]), ax.bbox)
    try:
        box = artist.get_window_extent(renderer)
    except Exception:  # an artist that cannot say where it is: take it as drawn
        return True
    return _overlaps(box, ax.bbox) and (box.width > 0 or box.height > 0)


def _axis_shows_scale(axis):
    return axis.get_visible() and any(t.get_visible() and t.get_text().strip() for t in axis.get_ticklabels())


def _has_data(ax):
    return bool(any(len(line.get_xdata()) for line in ax.lines) or ax.collections or ax.patches or ax.images)


def _cell(ax):
    spec = ax.get_subplotspec() if hasattr(ax, "get_subplotspec") else None
    if spec is None:
        return None, None
    return (spec.rowspan.start, spec.rowspan.stop), (spec.colspan.start, spec.colspan.stop)


def _label_from_sibling(ax, name, axes):
    """An axis without its own label is labelled by a panel sharing it in the same column (x) or row (y)."""
    shared = ax.get_shared_x_axes() if name == "x" else ax.get_shared_y_axes()
    rows, cols = _cell(ax)
    for other in axes:
        if other is ax or not shared.joined(ax, other):
            continue
        o_rows, o_cols = _cell(other)
        same = (o_cols == cols) if name == "x" else (o_rows == rows)
        if same and getattr(other, f"get_{name}label")().strip():
            return True
    return False


def _text_px(size_pt, width_in, display_px):
    """On-screen CSS pixels of a ``size_pt`` font in a figure ``width_in`` wide shown ``display_px`` wide."""
    return size_pt / 72.0 * display_px / width_in


def lint_figure(fig, *, diagram=False, display_px=COLUMN_PX, min_text_px=MIN_TEXT_PX):
    """What keeps ``fig`` from teaching: a list of problems, empty when there is none.

    The checks, for a figure shown ``display_px`` CSS pixels wide (the book's column):

    * every axis that shows a scale (tick labels) on axes with data has a label, its own or
      that of a panel sharing the axis in the same column (x) or row (y); a colourbar has a
      label; ``diagram=True`` (a registered scheme of boxes and arrows) skips this check;
    * every legend entry has a visible mark in the legend box, and the artist it names is
      drawn inside its axes (visible, with data in the view); a proxy artist that is on no
      axes (a coloured patch standing for a solution) needs only the visible mark;
    * no two tick labels of an axis overlap;
    * no text writes maths as plain text outside ``$...$`` ('x-hat', 'Qhat', '^2', 'theta_0',
      '+-', '||A||');
    * every text is at least ``min_text_px`` CSS pixels tall on screen, the figure being saved
      with a tight bounding box and shown ``display_px`` wide.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    diagram : bool, default False
    display_px : float, default :data:`COLUMN_PX`
    min_text_px : float, default :data:`MIN_TEXT_PX`

    Returns
    -------
    list of str
    """
    from matplotlib.text import Text

    problems = []
    # tick labels, legend handles and extents exist only once drawn; the extents are all the checks
    # read, so the figure is laid out without rasterizing a pixel (savefig rasterizes it once, later)
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    axes = [ax for ax in fig.axes if ax.get_visible()]

    def where(ax):
        title = ax.get_title() or ax.get_title("left") or ax.get_title("right")
        return f"panel {fig.axes.index(ax) + 1}" + (f" ({title!r})" if title else "")

    # labels
    for ax in axes:
        colorbar = getattr(ax, "_colorbar", None)
        if colorbar is not None:
            if not (ax.get_ylabel().strip() or ax.get_xlabel().strip()):
                problems.append(f"{where(ax)}: the colourbar has no label")
            continue
        if diagram or not ax.axison or not _has_data(ax):
            continue
        names = ("x", "y", "z") if getattr(ax, "name", "") == "3d" else ("x", "y")
        for name in names:
            axis = getattr(ax, f"{name}axis")
            if not _axis_shows_scale(axis):
                continue
            if getattr(ax, f"get_{name}label")().strip() or (name != "z" and _label_from_sibling(ax, name, axes)):
                continue
            problems.append(f"{where(ax)}: the {name} axis shows a scale but has no label (quantity and unit)")

    # legends
    legends = [(ax.get_legend(), [ax]) for ax in axes if ax.get_legend() is not None]
    legends += [(leg, axes) for leg in fig.legends]
    for leg, owners in legends:
        drawn = {}
        for ax in owners:
            for artist, label in zip(*ax.get_legend_handles_labels()):
                drawn.setdefault(label, []).append((artist, ax))
        for handle, text in zip(leg.legend_handles, leg.get_texts()):
            label = text.get_text()
            if handle is None or not _handle_visible(handle):
                problems.append(f"legend entry {label!r}: its mark in the legend is invisible")
                continue
            artists = drawn.get(label, [])
            if artists and not any(_drawn_in_view(a, ax, renderer) for a, ax in artists):
                problems.append(f"legend entry {label!r}: what it names is not drawn inside the axes "
                                "(invisible, no data, or outside the view)")

    # maths as plain text, and text size (tick labels of ticks outside the view are not drawn)
    hidden = set()
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis) + ((ax.zaxis,) if getattr(ax, "name", "") == "3d" else ()):
            lo, hi = sorted(axis.get_view_interval())
            span = (hi - lo) * 1e-6
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not lo - span <= tick.get_loc() <= hi + span:
                    hidden.update({id(tick.label1), id(tick.label2)})
    # tick labels that overlap one another (a log axis over less than a decade labels its minor ticks)
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            labels = [t for t in axis.get_ticklabels(which="both")
                      if t.get_visible() and t.get_text().strip() and id(t) not in hidden]
            boxes = [t.get_window_extent(renderer) for t in labels]
            clash = next(((labels[i], labels[j]) for i in range(len(boxes)) for j in range(i + 1, len(boxes))
                          if min(boxes[i].x1, boxes[j].x1) - max(boxes[i].x0, boxes[j].x0) > 1
                          and min(boxes[i].y1, boxes[j].y1) - max(boxes[i].y0, boxes[j].y0) > 1), None)
            if clash:
                problems.append(f"{where(ax)}: tick labels {clash[0].get_text()!r} and {clash[1].get_text()!r} of the "
                                f"{axis.axis_name} axis overlap")
    box = fig.get_tightbbox(renderer)
    width_in = box.width + 2 * 0.1  # savefig(bbox_inches="tight") pads 0.1 in on each side
    seen = set()
    for text in fig.findobj(Text):
        content = text.get_text()
        if not (text.get_visible() and content.strip()) or id(text) in hidden:
            continue
        if not _overlaps(text.get_window_extent(renderer), fig.bbox, tol=2.0):  # a tick label outside the view
            continue
        plain = _MATH.sub(" ", content)
        for pattern, advice in _ASCII_MATHS:
            m = pattern.search(plain)
            if m and (content, advice) not in seen:
                seen.add((content, advice))
                problems.append(f"text {content!r}: maths as plain text ({m.group(0)!r}); {advice}")
        px = _text_px(text.get_fontsize(), width_in, display_px)
        if px < min_text_px - 1e-9 and (content, "size") not in seen:
            seen.add((content, "size"))
            problems.append(f"text {content!r}: {text.get_fontsize():g} pt in a figure {width_in:.1f} in wide is "
                            f"{px:.1f} px on screen at {display_px:g} px (at least {min_text_px:g} px): a larger font "
                            "or a narrower figure")
    return problems


def lint_resolution(pixel_width, display_px=WIDEST_PX, resolution=RESOLUTION):
    """Problems with a saved image ``pixel_width`` pixels wide shown ``display_px`` CSS pixels wide (empty when sharp).

    The image must hold at least ``resolution`` saved pixels per displayed pixel.
    """
    if pixel_width < resolution * display_px:
        return [f"the saved image is {pixel_width} px wide, shown {display_px:g} px wide: below {resolution}x its "
                "displayed width, it blurs (raise the dpi)"]
    return []


def png_width(path):
    """Pixel width of a PNG file, from its header."""
    data = Path(path).read_bytes()[:24]
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path} is not a PNG file")
    return int.from_bytes(data[16:20], "big")


def _auto_dpi(fig, display_px=WIDEST_PX, resolution=RESOLUTION, drawn=False):
    """The smallest whole dpi, at least 150, at which the tight-cropped figure is ``resolution`` x ``display_px`` wide.

    ``drawn``: the figure was drawn since its last change (:func:`lint_figure` draws it), so its
    extents are current and it is not drawn again.
    """
    if not drawn:
        fig.canvas.draw()
    width_in = fig.get_tightbbox(fig.canvas.get_renderer()).width + 0.2
    return max(150, math.ceil(resolution * display_px / width_in) + 2)


def show_figure(fig, number, *, dpi=None):
    """Check ``fig`` (:func:`lint_figure`), save it as thesis figure ``number``, record it, show it with its caption.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    number : str
        Thesis figure number, e.g. ``"2.5c"``; must be in the registry.
    dpi : int, optional
        Default: the smallest at which the saved PNG is :data:`RESOLUTION` times as wide as
        the column it is shown in (at least 150).

    Returns
    -------
    FigureRecord or None
        The manifest record written; ``None`` when :data:`ENV_FIGURES_UNDRAWN` is ``"1"`` (nothing drawn).

    Raises
    ------
    FigureLintError
        When the figure has a problem :func:`lint_figure` finds, or the saved PNG is too
        coarse for its displayed width (:func:`lint_resolution`); nothing is recorded then.
    """
    registry = figure_registry()
    if number not in registry:
        raise KeyError(f"figure {number!r} is not in data/thesis_figures.json; known: {sorted(registry)}")
    if os.environ.get(ENV_FIGURES_UNDRAWN) == "1":
        import matplotlib.pyplot as plt

        plt.close(fig)
        return None
    info = registry[number]
    folder = figure_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / info.file
    problems = lint_figure(fig, diagram=info.diagram)
    auto = dpi is None
    dpi = _auto_dpi(fig, drawn=True) if auto else dpi   # lint_figure has just drawn it
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    for _ in range(3):  # the tight box moves a little with the dpi: scale up until the PNG is wide enough
        short = RESOLUTION * WIDEST_PX - png_width(path)
        if not auto or short <= 0:
            break
        dpi = math.ceil(dpi * RESOLUTION * WIDEST_PX / png_width(path)) + 1
        fig.savefig(path, dpi=dpi, bbox_inches="tight")
    problems += lint_resolution(png_width(path))
    if problems:
        import matplotlib.pyplot as plt

        plt.close(fig)
        path.unlink()
        raise FigureLintError(f"Figure {number} does not pass the figure lint:\n  - " + "\n  - ".join(problems))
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
    """The MyST figure directive showing ``info`` with its thesis number and caption.

    The image fills the column (:data:`COLUMN_PX` wide at 1280 px), the width
    :func:`lint_figure` checks the size of the figure's text at.
    """
    alt = info.caption.replace("\n", " ")
    return (
        f"```{{figure}} {url_prefix}/{info.file}\n"
        f":name: {info.file[:-4]}\n"
        f":alt: Figure {info.figure}: {alt}\n"
        f":width: 100%\n\n"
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
        width = png_width(path)  # in pixels, at the saved dpi
        display(Image(data=data, format="png", width=max(1, round(width * SCREEN_DPI / dpi))))
        display(Markdown(f"**Figure {info.figure}** ({info.source}). {info.caption}"))
