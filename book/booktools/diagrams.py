"""Block and graph diagrams drawn with matplotlib, so that they rebuild like every figure.

Two shapes cover the thesis's schematic figures: a graph of round nodes joined by arrows
(the Bayesian network of Fig. 3.1) and boxes of text joined by arrows (the loop of
Fig. 3.3, and later the schemes of Figs. 4.1-4.3).
"""

from __future__ import annotations

from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch

__all__ = ["draw_node", "draw_box", "draw_arrow", "bayesian_network"]


def draw_node(ax, xy, label, *, observed=False, radius=0.32, fontsize=12):
    """A round node; observed variables are filled grey, hidden ones white (Fig. 3.1)."""
    patch = Circle(xy, radius, facecolor="0.78" if observed else "white", edgecolor="black", lw=1.4, zorder=2)
    ax.add_patch(patch)
    ax.text(*xy, label, ha="center", va="center", fontsize=fontsize, zorder=3)
    return patch


def draw_box(ax, xy, text, *, width=2.6, height=1.0, color="#e8f0fb", fontsize=10):
    """A rounded box of text centred on ``xy``."""
    x, y = xy
    patch = FancyBboxPatch((x - width / 2, y - height / 2), width, height, boxstyle="round,pad=0.08",
                           facecolor=color, edgecolor="black", lw=1.2, zorder=2)
    ax.add_patch(patch)
    ax.text(x, y, text, ha="center", va="center", fontsize=fontsize, zorder=3)
    return patch


def draw_arrow(ax, start, end, *, text=None, rad=0.0, shrink=14, fontsize=9):
    """An arrow from ``start`` to ``end`` (optionally curved by ``rad``), with an optional label."""
    arrow = FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=14, lw=1.3, color="black",
                            connectionstyle=f"arc3,rad={rad}", shrinkA=shrink, shrinkB=shrink, zorder=1)
    ax.add_patch(arrow)
    if text:
        mx, my = (start[0] + end[0]) / 2, (start[1] + end[1]) / 2
        ax.text(mx, my + 0.18, text, ha="center", va="bottom", fontsize=fontsize)
    return arrow


def bayesian_network(ax, n_steps=4):
    """Fig. 3.1: the chain x_0 -> x_1 -> ... with an observed y_k below each x_k (k >= 1).

    Returns
    -------
    dict
        ``"hidden"`` and ``"observed"`` node patches and the ``"arrows"``.
    """
    if int(n_steps) < 2:
        raise ValueError(f"n_steps must be at least 2; got {n_steps}")
    hidden, observed, arrows = [], [], []
    for k in range(n_steps):
        hidden.append(draw_node(ax, (1.4 * k, 1.2), f"$x_{k}$"))
        if k:
            observed.append(draw_node(ax, (1.4 * k, 0.0), f"$y_{k}$", observed=True))
            arrows.append(draw_arrow(ax, (1.4 * (k - 1), 1.2), (1.4 * k, 1.2)))
            arrows.append(draw_arrow(ax, (1.4 * k, 1.2), (1.4 * k, 0.0)))
    ax.text(1.4 * n_steps - 0.4, 1.2, r"$\cdots$", ha="center", va="center", fontsize=16)
    ax.set_xlim(-0.6, 1.4 * n_steps)
    ax.set_ylim(-0.6, 1.8)
    ax.set_aspect("equal")
    ax.axis("off")
    return {"hidden": hidden, "observed": observed, "arrows": arrows}
