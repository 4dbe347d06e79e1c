"""Figures and tables of the pages beyond the thesis (B estimated, predicted or filtered, z = c2 x)."""

from __future__ import annotations

import re

import numpy as np
from matplotlib.ticker import NullFormatter

from booktools import plots
from booktools.report import and_list, interval_text, markdown_table
from ddfilter_lite.comparison.open_questions import stored_name
from ddfilter_lite.comparison.paired import paired_difference

__all__ = ["estimate_b_table", "estimate_b_figure", "paired_rows", "predicted_rows",
           "predicted_figure", "partial_rows", "partial_losses", "partial_figure", "sweep_medians", "sweep_figure",
           "names_words", "where_words"]


def names_words(names, among, noun="experiment"):
    """Word the ``names`` picked out of ``among``: ``"every <noun>"``, ``"no <noun>"``, or the names in the order of ``among``.

    Raises
    ------
    ValueError
        When a name is not in ``among``, or ``among`` is empty.

    Examples
    --------
    >>> among = ["E1", "E2", "E3"]
    >>> names_words(["E3", "E1"], among), names_words(among, among), names_words([], among)
    ('E1 and E3', 'every experiment', 'no experiment')
    >>> names_words(["E2"], among, noun="size")
    'E2'
    """
    among, picked = list(among), set(names)
    if not among:
        raise ValueError("names_words needs at least one name to pick from")
    if picked - set(among):
        raise ValueError(f"names not among {among}: {sorted(map(str, picked - set(among)))}")
    ordered = [n for n in among if n in picked]
    if not ordered:
        return f"no {noun}"
    if len(ordered) == len(among) and len(among) > 1:
        return f"every {noun}"
    return and_list(ordered)


def where_words(groups, among, noun="experiment", prep="in"):
    """Word a split of ``among`` into groups: ``"<phrase> <prep> <names>"`` for each group that holds a name, joined by ``"; "``.

    ``groups`` maps a phrase to the names it holds; every name of ``among`` is in exactly one group.
    Empty groups are left out, so no clause says "in no experiment"; a group that holds every name
    reads ``"<phrase> <prep> every <noun>"``.

    Raises
    ------
    ValueError
        When the groups do not split ``among``: a name in two groups, in none, or not in ``among``.

    Examples
    --------
    >>> among = ["E1", "E2", "E3"]
    >>> where_words({"ahead": ["E1", "E2"], "behind": [], "level": ["E3"]}, among)
    'ahead in E1 and E2; level in E3'
    >>> where_words({"ahead": among, "behind": []}, among)
    'ahead in every experiment'
    """
    among = list(among)
    held = [n for names in groups.values() for n in names]
    if sorted(map(str, held)) != sorted(map(str, among)) or len(set(held)) != len(held):
        raise ValueError(f"the groups must split {among} (each name in exactly one group); got {dict(groups)}")
    return "; ".join(f"{phrase} {prep} {names_words(names, among, noun)}" for phrase, names in groups.items() if names)


def estimate_b_table(res, solutions):
    """Median fit per state and of the mean over the states, and the failures, per solution."""
    rows = []
    for s in solutions:
        f = res[stored_name("fit", s)]
        med = np.nanmedian(f, axis=0)
        rows.append((s, *(f"{m:.1f}" for m in med), f"{np.nanmedian(f.mean(axis=1)):.1f}",
                     int(np.nansum(res[stored_name("failed", s)]))))
    n = res[stored_name("fit", solutions[0])].shape[1]
    return markdown_table(rows, ["solution", *(f"median fit, state {i + 1}" for i in range(n)),
                                 "median of the mean over states", "failed"])


def estimate_b_figure(res, solutions):
    """Fig. B8.1: boxplots of the state-averaged fit of each solution (B known or estimated)."""
    fig, ax = plots.new_figure(width=7.2, height=3.6)
    data = [res[stored_name("fit", s)].mean(axis=1) for s in solutions]
    data = [d[np.isfinite(d)] for d in data]
    box = ax.boxplot(data, showfliers=False, patch_artist=True, medianprops=dict(color="black"))
    for patch, s in zip(box["boxes"], solutions):
        patch.set_facecolor(plots.SOLUTION_COLORS.get(s.split(",")[0], "0.8"))
        patch.set_alpha(0.6)
    ax.set_xticks(range(1, len(solutions) + 1), [plots.solution_label(s).replace(", ", ",\n") for s in solutions],
                  fontsize=8)
    ax.set_xlabel("solution")
    ax.set_ylabel("NRMSE fit (%), mean over the states")
    ax.grid(axis="y", alpha=0.3)
    return fig


def paired_rows(res, pairs, component_mean=lambda f: f.mean(axis=1)):
    """``(a - b)`` paired median and 95 % interval of the state-averaged fit, for each pair ``(a, b)``.

    Returns the markdown table and ``{(a, b): paired_difference(...)}``; a replica where either
    fit is NaN (a failed solution) is left out of that pair.

    Examples
    --------
    >>> import numpy as np
    >>> res = {"fit_A": np.array([[80.0, 82], [70, 72], [75, 75], [90, 92], [60, 60], [85, 85]]),
    ...        "fit_B": np.full((6, 2), 70.0)}
    >>> table, d = paired_rows(res, [("A", "B")])
    >>> d[("A", "B")]["median"], d[("A", "B")]["n"]
    (8.0, 6)
    """
    rows, out = [], {}
    for a, b in pairs:
        d = paired_difference(component_mean(res[stored_name("fit", a)]), component_mean(res[stored_name("fit", b)]))
        out[(a, b)] = d
        rows.append((f"{a} - {b}", f"{d['median']:+.2f}", interval_text(d["ci"]), d["n"]))
    return markdown_table(rows, ["difference of fits", "median", "95 % interval", "paired replicas"]), out


def predicted_rows(results):
    """Per experiment: median relative parameter error and median loss to its own optimum, both estimates."""
    rows = []
    for name, res in results.items():
        ef, ep = (res[stored_name("theta_error", k)] for k in ("filtered", "predicted"))
        # a failed replica is a row of NaN: row means keep it NaN, the medians leave it out
        lf, lp = (np.mean(res[stored_name("fit_baseline", k)] - res[stored_name("fit", k)], axis=1)
                  for k in ("filtered", "predicted"))
        ff, fp = (np.nanmedian(np.mean(res[stored_name("fit", k)], axis=1)) for k in ("filtered", "predicted"))
        rows.append((name, f"{np.nanmedian(ef):.3f}", f"{np.nanmedian(ep):.3f}", f"{np.nanmedian(lf):.2f}",
                     f"{np.nanmedian(lp):.2f}", f"{ff:.1f}", f"{fp:.1f}", res.n_failed))
    return markdown_table(rows, ["experiment", "theta error, filtered", "theta error, predicted",
                                 "loss to its optimum, filtered", "loss to its optimum, predicted",
                                 "fit, filtered", "fit, predicted", "failed replicas"])


def predicted_figure(results):
    """Fig. B8.3: boxplots of the relative parameter error of the direct filter fitted on each estimate."""
    from matplotlib.patches import Patch

    fig, ax = plots.new_figure(width=6.4, height=3.4)
    handles = []
    names = list(results)
    pos = np.arange(len(names))
    for shift, kind, color in ((-0.18, "filtered", plots.COLORS["estimate"]), (0.18, "predicted", plots.COLORS["prediction"])):
        key, label = stored_name("theta_error", kind), f"{kind} estimate"
        data = [results[n][key][np.isfinite(results[n][key])] for n in names]
        box = ax.boxplot(data, positions=pos + shift, widths=0.3, showfliers=False, patch_artist=True,
                         medianprops=dict(color="black"))
        for patch in box["boxes"]:
            patch.set_facecolor(color)
            patch.set_alpha(0.5)
        handles.append(Patch(facecolor=color, alpha=0.5, label=label))
    ax.set_xticks(pos, names)
    ax.set_yscale("log")
    ax.set_xlabel("experiment")
    ax.set_ylabel(r"$\|\hat\theta - \theta_0\| / \|\theta_0\|$")
    ax.legend(handles=handles, fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    return fig


def partial_losses(results, orders):
    """Median loss of fit to the Baseline, ``Baseline - Direct`` per replica, per result and order.

    ``results`` maps a label (a desired variable at a size) to replica arrays named by
    :func:`~ddfilter_lite.comparison.open_questions.stored_name`; the result is
    ``{label: {order: median}}``, the median over the replicas where both fits are finite.

    Examples
    --------
    >>> import numpy as np
    >>> res = {"fit_baseline": np.array([80.0, 82, 84]), "fit_direct_1": np.array([70.0, np.nan, 83]),
    ...        "fit_direct_2": np.array([79.0, 80, 80])}
    >>> partial_losses({"x1": res}, (1, 2))
    {'x1': {1: 5.5, 2: 2.0}}
    """
    return {name: {n: float(np.nanmedian(res[stored_name("fit", "baseline")] - res[stored_name("fit", "direct", n)]))
                   for n in orders} for name, res in results.items()}


def partial_rows(results, orders):
    """Per desired variable and size: median fit of the Baseline, each direct order and the subspace route,
    and per order the fits that converged and those whose stability barrier acted."""
    rows = []
    for name, res in results.items():
        cells = [f"{np.nanmedian(res[stored_name('fit', 'baseline')]):.1f}"]
        cells += [f"{np.nanmedian(res[stored_name('fit', 'direct', n)]):.1f}" for n in orders]
        cells += [f"{np.nanmedian(res[stored_name('fit', 'subspace')]):.1f}"]
        for kind in ("converged", "constrained"):
            cells.append(" / ".join(str(int(np.nansum(res[stored_name(kind, "direct", n)]))) for n in orders))
        rows.append((name, *cells, res.n, res.n_failed))
    per_order = "orders " + " / ".join(str(n) for n in orders)
    return markdown_table(rows, ["z", "Baseline", *(f"Direct, order {n}" for n in orders), "N4SID + regression",
                                 f"converged ({per_order})", f"barrier active ({per_order})", "replicas",
                                 "failed replicas"])


def partial_figure(results, orders, sizes):
    """Median loss to the Baseline against the order, one panel per size (``results[(z, size)]``)."""
    fig, axes = plots.new_figure(ncols=len(sizes), width=min(3.3, 6.8 / len(sizes)), height=3.0, sharey=True)
    axes = np.atleast_1d(axes).ravel()
    losses = partial_losses(results, orders)
    for ax, size in zip(axes, sizes):
        for (name, n_id), loss in losses.items():
            if n_id == size:
                ax.plot(orders, [loss[n] for n in orders], "o-", label=_desired_label(name))
        ax.axhline(0, color="black", lw=0.8)
        ax.set_xticks(list(orders))
        ax.set_xlabel("order of the direct filter")
        ax.set_title(f"$N_{{ID}}$ = {size}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("median loss of fit to the Baseline (%)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def _desired_label(name):
    """A desired variable as maths: ``"x1 - x2 + x3"`` -> ``"$z = x_1 - x_2 + x_3$"``."""
    return "$z = " + re.sub(r"\bx(\d)\b", r"x_\1", str(name)) + "$"


def sweep_medians(by_size, solutions):
    """Per solution, the median over the replicas of the state-averaged fit, one entry per size of ``by_size``.

    Examples
    --------
    >>> import numpy as np
    >>> by_size = {200: {"fit_Direct": np.array([[60.0, 70], [80, 90], [np.nan, 0]])},
    ...            400: {"fit_Direct": np.array([[70.0, 80], [72, 82], [74, 84]])}}
    >>> sweep_medians(by_size, ["Direct"])
    {'Direct': [75.0, 77.0]}
    """
    return {s: [float(np.nanmedian(by_size[n][stored_name("fit", s)].mean(axis=1))) for n in by_size]
            for s in solutions}


def sweep_figure(by_size, solutions):
    """Fig. B8.2: the median state-averaged fit of each solution against the identification size."""
    fig, ax = plots.new_figure(width=6.4, height=3.6)
    sizes = list(by_size)
    for s, med in sweep_medians(by_size, solutions).items():
        ax.plot(sizes, med, marker="o", label=plots.solution_label(s), color=plots.SOLUTION_COLORS.get(s.split(",")[0]),
                ls="--" if "estimated" in s or "N4SID" in s else "-")
    ax.set_xscale("log")
    ax.set_xticks(sizes, plots.size_labels(sizes, ax))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("identification samples $N_{ID}$")
    ax.set_ylabel("median NRMSE fit (%), mean over states")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncols=2, frameon=False)
    ax.grid(alpha=0.3)
    return fig
