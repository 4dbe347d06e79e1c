r"""The book's small plotting vocabulary, shared by every chapter.

One colour per role, the same in every figure: readings blue, predictions red, filter
estimates and the truth black or dark, admissible regions shaded. Chapter 7's four
solutions keep the colours of the thesis captions (Baseline blue, Standard QR red,
Standard $\hat{Q}\hat{R}$ yellow, Direct purple). The solutions keep their ASCII names in
code (``"Standard QhatRhat"``); a figure shows them as maths (:func:`solution_label`).
Nothing here runs at import time; every helper draws on the axes it is given and returns
what it drew.

Every figure is shown at the width of the book's column and checked by
:func:`booktools.figures.lint_figure`: a figure 6.4 in wide keeps its text at 7 pt or
more, a wider one proportionally more (:data:`TEXT_PT`).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "COLORS",
    "SOLUTION_COLORS",
    "TEXT_PT",
    "solution_label",
    "new_figure",
    "plot_readings",
    "plot_track",
    "shade_band",
    "plot_residual_analysis",
    "boxplot_by_solution",
    "histogram_by_solution",
    "legend_for_solutions",
    "errorbars_by_size",
    "size_labels",
]

COLORS = {
    "reading": "#1f77b4",
    "prediction": "#d62728",
    "estimate": "#1f77b4",
    "truth": "black",
    "hypothesis": "#d62728",
    "residual": "black",
    "band": "#2ca02c",
}

SOLUTION_COLORS = {
    "Baseline": "#1f77b4",
    "Standard QR": "#d62728",
    "Standard QhatRhat": "#e6b800",
    "Direct": "#7b3fa0",
    "Direct ARX": "#8c8c8c",
    "Standard N4SID": "#2ca02c",
}


#: Font size (pt) of legends and small titles in a figure about 6.4 in wide shown at the column's width.
TEXT_PT = 8


def solution_label(name):
    """A solution's name as a figure shows it: ``"Standard QhatRhat, B estimated"`` -> ``"Standard $\\hat{Q}\\hat{R}$, B estimated"``."""
    return str(name).replace("QhatRhat", r"$\hat{Q}\hat{R}$")


def new_figure(nrows=1, ncols=1, *, width=6.4, height=3.6, **kwargs):
    """A figure with a light grid on every axes; returns ``(fig, axes)``.

    ``axes`` is a single Axes for a 1x1 layout, else the array from ``plt.subplots``.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False, **kwargs)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    return fig, (axes[0, 0] if axes.size == 1 else axes)


def plot_readings(ax, t, z, error=None, *, label="readings", color=None, **kwargs):
    """Readings as dots, with symmetric error bars when ``error`` is given."""
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    if t.shape != z.shape:
        raise ValueError(f"t and z must have the same shape; got {t.shape} and {z.shape}")
    color = color or COLORS["reading"]
    if error is None:
        return ax.plot(t, z, "o", color=color, label=label, **kwargs)
    return ax.errorbar(t, z, yerr=error, fmt="o", color=color, capsize=4, label=label, **kwargs)


def plot_track(ax, t, x, role, *, label=None, **kwargs):
    """A time series drawn in the style of its ``role`` (a key of :data:`COLORS`)."""
    if role not in COLORS:
        raise ValueError(f"role must be one of {sorted(COLORS)}; got {role!r}")
    styles = {"prediction": dict(ls="none", marker="v"), "truth": dict(ls="-", lw=1.2),
              "estimate": dict(ls="-", marker="s", ms=4), "hypothesis": dict(ls=":", lw=1.2)}
    style = {**styles.get(role, dict(ls="-")), **kwargs}
    return ax.plot(t, x, color=COLORS[role], label=label, **style)


def shade_band(ax, lo, hi, *, orientation="horizontal", label=None, **kwargs):
    """Shade the band ``lo <= value <= hi`` (horizontal: a range of y values)."""
    if lo > hi:
        raise ValueError(f"empty band: lo = {lo} > hi = {hi}")
    style = dict(color=COLORS["band"], alpha=0.25, label=label, **kwargs)
    if lo == hi:  # a single admissible value: draw it as a line
        line = ax.axhline if orientation == "horizontal" else ax.axvline
        if orientation in ("horizontal", "vertical"):
            return line(lo, color=style["color"], lw=2.5, label=label)
    if orientation == "horizontal":
        return ax.axhspan(lo, hi, **style)
    if orientation == "vertical":
        return ax.axvspan(lo, hi, **style)
    raise ValueError(f"orientation must be 'horizontal' or 'vertical'; got {orientation!r}")


def plot_residual_analysis(analysis, *, residual_names=None, input_names=None, title=None):
    """Figs. 7.5/7.6 style: residual autocorrelation (left) and residual-input cross-correlation.

    One row per residual component; the first column shows the whiteness test, the others
    the independence test for each filter input, with the confidence band shaded (in the
    legend of the first panel). The panels of a column share their lag axis.

    Returns
    -------
    fig, axes
    """
    ne = analysis.acf.shape[1]
    nu = analysis.ccf.shape[2]
    residual_names = residual_names or [f"$e_{i + 1}$" for i in range(ne)]
    input_names = input_names or [f"$u_{j + 1}$" for j in range(nu)]
    width = 3.4 if nu == 1 else 2.5
    fig, axes = new_figure(ne, 1 + nu, width=width, height=2.3, sharex="col")
    band = dict(color="0.85", label=f"{100 * analysis.level:.0f} % bounds")
    lags_auto = np.arange(analysis.acf.shape[0])
    for i in range(ne):
        ax = axes[i, 0]
        ax.axhspan(-analysis.bound, analysis.bound, **band)
        ax.vlines(lags_auto[1:], 0, analysis.acf[1:, i], color=COLORS["reading"], lw=2)
        ax.set_title(f"autocorrelation of {residual_names[i]}", fontsize=TEXT_PT + 1)
        ax.set_ylabel("autocorrelation")
        for j in range(nu):
            ax = axes[i, 1 + j]
            ax.axhspan(-analysis.bound, analysis.bound, **band)
            ax.vlines(analysis.lags, 0, analysis.ccf[:, i, j], color=COLORS["prediction"], lw=2)
            ax.set_title(f"{residual_names[i]} against {input_names[j]}", fontsize=TEXT_PT + 1)
            ax.set_ylabel("cross-correlation")
    for ax in axes[-1]:
        ax.set_xlabel("lag")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=TEXT_PT + 1, loc="upper center",
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    return fig, axes


def boxplot_by_solution(ax, groups, solutions, *, truth=None, positions_per_group=None, group_labels=None,
                        ylabel=None, width=0.7):
    """Side-by-side boxplots, one colour per solution (the thesis's Figs. 7.1-7.8 and 7.14).

    Parameters
    ----------
    ax : Axes
    groups : list of dict
        One dict per group (an experiment, a state): solution -> 1-D array of values.
        NaNs (failed replicas) are left out of the box.
    solutions : list of str
        Which solutions to draw, in order (keys of :data:`SOLUTION_COLORS`).
    truth : list of float, optional
        One reference value per group, drawn as a black line across the group.
    group_labels : list of str, optional

    Returns
    -------
    dict
        The boxplot artists of each solution.
    """
    n_sol = len(solutions)
    artists = {}
    for j, sol in enumerate(solutions):
        pos = [g * (n_sol + 1) + j for g in range(len(groups))]
        data = [np.asarray(grp[sol], dtype=float) for grp in groups]
        data = [d[np.isfinite(d)] for d in data]
        bp = ax.boxplot(data, positions=pos, widths=width, patch_artist=True, showfliers=True,
                        flierprops=dict(marker=".", markersize=3, alpha=0.5))
        for box in bp["boxes"]:
            box.set_facecolor(SOLUTION_COLORS[sol])
            box.set_alpha(0.75)
        for med in bp["medians"]:
            med.set_color("black")
        artists[sol] = bp
    centres = [g * (n_sol + 1) + (n_sol - 1) / 2 for g in range(len(groups))]
    if truth is not None:
        for c, t in zip(centres, truth):
            ax.hlines(t, c - n_sol / 2, c + n_sol / 2, color=SOLUTION_COLORS["Baseline"], lw=1.6, ls="--")
    ax.set_xticks(centres, group_labels or [str(g + 1) for g in range(len(groups))])
    if ylabel:
        ax.set_ylabel(ylabel)
    return artists


def legend_for_solutions(ax, solutions, **kwargs):
    """A legend with one coloured patch per solution (named by :func:`solution_label`).

    ``extra=[artists]`` appends entries (a dashed line standing for the truth); other keywords go to ``ax.legend``.
    """
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=SOLUTION_COLORS[s], alpha=0.75, label=solution_label(s)) for s in solutions]
    handles += kwargs.pop("extra", [])
    return ax.legend(handles=handles, **kwargs)


def histogram_by_solution(ax, values, solutions, *, truth=None, bins=40, range_=None):
    """Overlaid histograms per solution (the thesis's Figs. 7.9-7.13), with the true value marked."""
    finite = [np.asarray(values[s], dtype=float) for s in solutions]
    finite = [v[np.isfinite(v)] for v in finite]
    if range_ is None:
        allv = np.concatenate(finite) if finite else np.array([0.0])
        lo, hi = np.percentile(allv, [1, 99]) if allv.size else (0.0, 1.0)
        if truth is not None:
            lo, hi = min(lo, truth), max(hi, truth)
        pad = 0.05 * (hi - lo or 1.0)
        range_ = (lo - pad, hi + pad)
    for s, v in zip(solutions, finite):
        ax.hist(np.clip(v, *range_), bins=bins, range=range_, color=SOLUTION_COLORS[s], alpha=0.55,
                label=solution_label(s))
    if truth is not None:
        ax.axvline(truth, color=SOLUTION_COLORS["Baseline"], lw=1.6, ls="--", label="truth (Baseline)")
    return range_


def size_labels(sizes, ax=None, ratio=2.5, spacing_in=0.5):
    """Tick labels for sample sizes on a log axis: a size is labelled when it is at least ``ratio`` times the last
    labelled one (the first always is), so that labels do not run into one another; the others get ``""``.

    With ``ax``, the ratio follows from the axes' width instead: labels at least ``spacing_in`` inches apart.

    Examples
    --------
    >>> size_labels([100, 200, 500, 1000, 2000, 6000])
    ['100', '', '500', '', '2000', '6000']
    """
    sizes = [int(n) for n in sizes]
    if ax is not None and len(sizes) > 1 and max(sizes) > min(sizes):
        width_in = ax.get_position().width * ax.figure.get_figwidth()
        decades = np.log10(max(sizes) / min(sizes)) / 0.9   # the data span about 90 % of the axis
        ratio = 10 ** (spacing_in * decades / width_in)
    labels, last = [], None
    for n in sizes:
        keep = last is None or n >= ratio * last
        labels.append(str(n) if keep else "")
        last = n if keep else last
    return labels


def errorbars_by_size(ax, values, *, k=2, spread="se", shift=1.0, **kwargs):
    """Mean +- ``k`` standard errors (``spread="se"``) or deviations (``"sd"``) against the sample size.

    ``values`` maps a sample size ``N`` to the Monte-Carlo estimates at that size; the sizes
    are drawn on a log axis, multiplied by ``shift`` (to set several estimators side by side).
    """
    from matplotlib.ticker import NullFormatter

    from ddfilter_lite.comparison.paired import mean_with_error

    sizes = np.array(sorted(values))
    stats = [mean_with_error(values[n]) for n in sizes]
    ax.errorbar(sizes * shift, [st["mean"] for st in stats], yerr=[k * st[spread] for st in stats], fmt="o",
                capsize=3, **kwargs)
    ax.set_xscale("log")
    ax.set_xticks(sizes, size_labels(sizes, ax))   # the sizes drawn, not a log axis's minor labels
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("identification samples $N$")
