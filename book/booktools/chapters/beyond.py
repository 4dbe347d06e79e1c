"""Figures and tables of the pages beyond the thesis (B estimated, predicted or filtered, z = c2 x)."""

from __future__ import annotations

import numpy as np

from booktools import plots
from booktools.report import markdown_table
from ddfilter_lite.comparison.paired import paired_difference

__all__ = ["fit_key", "failed_key", "estimate_b_table", "estimate_b_figure", "paired_rows", "predicted_rows",
           "predicted_figure", "partial_rows", "partial_figure", "sweep_medians", "sweep_figure"]


def fit_key(solution):
    """The stored array of a solution's fit in :func:`ddfilter_lite.comparison.open_questions.estimate_b_replica`."""
    return "fit_" + solution.replace(",", "").replace(" ", "_")


def failed_key(solution):
    return "failed_" + solution.replace(",", "").replace(" ", "_")


def estimate_b_table(res, solutions):
    """Median fit per state and of the mean over the states, and the failures, per solution."""
    rows = []
    for s in solutions:
        f = res[fit_key(s)]
        med = np.nanmedian(f, axis=0)
        rows.append((s, *(f"{m:.1f}" for m in med), f"{np.nanmedian(f.mean(axis=1)):.1f}",
                     int(np.nansum(res[failed_key(s)]))))
    n = res[fit_key(solutions[0])].shape[1]
    return markdown_table(rows, ["solution", *(f"median fit, state {i + 1}" for i in range(n)),
                                 "median of the mean over states", "failed"])


def estimate_b_figure(res, solutions):
    fig, ax = plots.new_figure(width=7.6, height=3.8)
    data = [res[fit_key(s)].mean(axis=1) for s in solutions]
    data = [d[np.isfinite(d)] for d in data]
    box = ax.boxplot(data, showfliers=False, patch_artist=True)
    for patch, s in zip(box["boxes"], solutions):
        patch.set_facecolor(plots.SOLUTION_COLORS.get(s.split(",")[0], "0.8"))
        patch.set_alpha(0.6)
    ax.set_xticks(range(1, len(solutions) + 1), [s.replace(", ", ",\n") for s in solutions], fontsize=8)
    ax.set_ylabel("NRMSE fit, mean over the states")
    ax.grid(axis="y", alpha=0.3)
    return fig


def paired_rows(res, pairs, component_mean=lambda f: f.mean(axis=1)):
    """``(a - b)`` paired median and 95 % interval of the state-averaged fit, for each pair ``(a, b)``."""
    rows, out = [], {}
    for a, b in pairs:
        d = paired_difference(component_mean(res[fit_key(a)]), component_mean(res[fit_key(b)]))
        out[(a, b)] = d
        rows.append((f"{a} - {b}", f"{d['median']:+.2f}", f"[{d['ci'][0]:+.2f}, {d['ci'][1]:+.2f}]", d["n"]))
    return markdown_table(rows, ["difference of fits", "median", "95 % interval", "paired replicas"]), out


def predicted_rows(results):
    """Per experiment: median relative parameter error and median loss to its own optimum, both estimates."""
    rows = []
    for name, res in results.items():
        ef, ep = res["theta_error_filtered"], res["theta_error_predicted"]
        # a failed replica is a row of NaN: row means keep it NaN, the medians leave it out
        lf = np.mean(res["fit_baseline_filtered"] - res["fit_filtered"], axis=1)
        lp = np.mean(res["fit_baseline_predicted"] - res["fit_predicted"], axis=1)
        rows.append((name, f"{np.nanmedian(ef):.3f}", f"{np.nanmedian(ep):.3f}", f"{np.nanmedian(lf):.2f}",
                     f"{np.nanmedian(lp):.2f}", f"{np.nanmedian(np.mean(res['fit_filtered'], axis=1)):.1f}",
                     f"{np.nanmedian(np.mean(res['fit_predicted'], axis=1)):.1f}", res.n_failed))
    return markdown_table(rows, ["experiment", "theta error, filtered", "theta error, predicted",
                                 "loss to its optimum, filtered", "loss to its optimum, predicted",
                                 "fit, filtered", "fit, predicted", "failed replicas"])


def predicted_figure(results):
    fig, ax = plots.new_figure(width=7.2, height=3.6)
    names = list(results)
    pos = np.arange(len(names))
    for shift, key, label, color in ((-0.18, "theta_error_filtered", "filtered estimate", plots.COLORS["estimate"]),
                                     (0.18, "theta_error_predicted", "predicted estimate", plots.COLORS["prediction"])):
        data = [results[n][key][np.isfinite(results[n][key])] for n in names]
        box = ax.boxplot(data, positions=pos + shift, widths=0.3, showfliers=False, patch_artist=True)
        for patch in box["boxes"]:
            patch.set_facecolor(color)
            patch.set_alpha(0.5)
        ax.plot([], [], "s", color=color, alpha=0.5, label=label)
    ax.set_xticks(pos, names)
    ax.set_yscale("log")
    ax.set_ylabel(r"$\|\hat\theta - \theta_0\| / \|\theta_0\|$")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return fig


def partial_rows(results, orders):
    """Per desired variable: median fit of the Baseline, each direct order and the subspace route."""
    rows = []
    for name, res in results.items():
        cells = [f"{np.nanmedian(res['fit_baseline']):.1f}"]
        cells += [f"{np.nanmedian(res[f'fit_direct_{n}']):.1f}" for n in orders]
        cells += [f"{np.nanmedian(res['fit_subspace']):.1f}", res.n_failed]
        rows.append((name, *cells))
    return markdown_table(rows, ["z", "Baseline", *(f"Direct, order {n}" for n in orders), "N4SID + regression",
                                 "failed replicas"])


def partial_figure(results, orders):
    fig, ax = plots.new_figure(width=7.2, height=3.6)
    names = list(results)
    for name in names:
        res = results[name]
        base = res["fit_baseline"]
        losses = [np.nanmedian(base - res[f"fit_direct_{n}"]) for n in orders]
        ax.plot(orders, losses, "o-", label=name)
    ax.axhline(0, color="black", lw=0.8)
    ax.set_xticks(list(orders))
    ax.set_xlabel("order of the direct filter")
    ax.set_ylabel("median loss of fit to the Baseline")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def sweep_medians(by_size, solutions):
    """Per size and solution, the median of the state-averaged fit."""
    return {s: [float(np.nanmedian(by_size[n][fit_key(s)].mean(axis=1))) for n in by_size] for s in solutions}


def sweep_figure(by_size, solutions):
    fig, ax = plots.new_figure(width=6.6, height=3.8)
    sizes = list(by_size)
    for s, med in sweep_medians(by_size, solutions).items():
        ax.plot(sizes, med, marker="o", label=s, color=plots.SOLUTION_COLORS.get(s.split(",")[0]),
                ls="--" if "estimated" in s or "N4SID" in s else "-")
    ax.set_xscale("log")
    ax.set_xlabel("identification samples $N_{ID}$")
    ax.set_ylabel("median NRMSE fit, mean over states")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return fig
