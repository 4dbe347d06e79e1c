"""Chapter 1's figure: Table 1.1 and the milestones of Sections 1.2-1.4 as a timeline (Fig. 1.1)."""

from __future__ import annotations

import textwrap

from matplotlib.lines import Line2D

from ddfilter_lite import history, thesis_data

__all__ = ["SCOPE_COLORS", "draw_timeline"]

# Scope classes for colouring the timeline, read off the table's "comment" column.
SCOPE_COLORS = {
    "linear, stationary": "#1f77b4",
    "linear, non-stationary": "#2ca02c",
    "nonlinear": "#d62728",
}


def draw_timeline(ax, data=None):
    """Table 1.1 and the milestones of Sections 1.2-1.4 on one time axis.

    One line per entry, oldest at the top. Table rows are circles coloured by scope
    (:data:`SCOPE_COLORS`), filled for an exact solution and open for an approximate
    one; milestones the text names but the table does not are grey diamonds. The eras
    of Sections 1.2-1.4 are shaded bands. The text grows with the figure's width, so that
    it stays readable when the figure is shown at the column's width (9 pt for a 8 in figure,
    about 1.1 pt per inch of width, never below 7.5 pt).
    """
    data = data or thesis_data.load("ch01_history")
    fs = max(7.5, 1.1 * ax.figure.get_figwidth())
    rows = [history.TableRow(**row) for row in data["table_1_1"]]
    items = [(r.year, 0, r) for r in rows] + [(m["year"], 1, m) for m in data.get("milestones", [])]
    items.sort(key=lambda t: (t[0], t[1]))
    band_colors = ["#efefef", "#e1eaf6", "#e4f2e4", "#f7e6df"]
    for era, color in zip(data["eras"], band_colors):
        ax.axvspan(era["start"], era["end"], color=color, zorder=0)
        ax.text((era["start"] + era["end"]) / 2, -0.9, textwrap.fill(era["name"], 20), ha="center", va="bottom",
                fontsize=fs, color="0.2")
    for y, (year, is_milestone, item) in enumerate(items):
        if is_milestone:
            ax.plot(year, y, "D", ms=6, color="0.45", zorder=3)
            label, color = f"{item['event']} ({year}, Sec. {item['section']})", "0.3"
        else:
            c = SCOPE_COLORS[history.scope_class(item)]
            ax.plot(year, y, "o", ms=7.5, color=c, mfc=c if item.exact else "white", mew=1.8, zorder=3)
            label, color = f"{item.authors} ({year}): {item.method}", "black"
        left = year > 1965
        ax.annotate(label, (year, y), xytext=(-8 if left else 8, 0), textcoords="offset points", fontsize=fs,
                    va="center", ha="right" if left else "left", color=color, zorder=4)
    ax.set_xlim(1895, 2002)
    ax.set_ylim(len(items) - 0.3, -1.2)
    ax.set_yticks([])
    ax.set_xlabel("year", fontsize=fs)
    ax.tick_params(labelsize=fs)
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    ax.grid(axis="x", color="white", lw=0.8)
    handles = [Line2D([], [], ls="", marker="o", ms=7.5, color=c, mfc=c, label=name) for name, c in SCOPE_COLORS.items()]
    handles += [Line2D([], [], ls="", marker="o", ms=7.5, color="black", mfc="white", label="approximate solution"),
                Line2D([], [], ls="", marker="D", ms=6, color="0.45", label="named in the text only")]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncols=3, fontsize=fs, frameon=False)
    return ax
