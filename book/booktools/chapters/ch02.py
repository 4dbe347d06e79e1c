"""Chapter 2's figures: the noisy scales (Figs. 2.1-2.3, B2.1), one predict-correct step (Fig. 2.4),
the g-h filter on the weight readings (Fig. 2.5) and its stability region (Fig. B2.2).

Each function draws from numbers the chapter computed and returns the figure for
:func:`booktools.figures.show_figure`; nothing here draws random numbers.
"""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D

from booktools import plots
from ddfilter_lite.foundations import scales

__all__ = ["two_scales_figure", "running_mean_figure", "paths_figure", "readings_figure", "step_figure",
           "gh_run_figure", "stability_figure"]


def two_scales_figure(readings, errors):
    """Figs. 2.1a-c: two readings with their maximum errors and the band both admit."""
    band = scales.consistent_interval(readings, errors)
    fig, ax = plots.new_figure(width=5.0, height=3.4)
    plots.plot_readings(ax, [0, 1], readings, error=errors, label="readings with max. error")
    admissible = f"{band.lo:g} kg" if band.lo == band.hi else f"{band.lo:g} to {band.hi:g} kg"
    plots.shade_band(ax, band.lo, band.hi, label=f"weights both admit: {admissible}")
    ax.set_xticks([0, 1], ["scale A", "scale B"])
    ax.set_xlabel("scale")
    ax.set_xlim(-0.6, 1.6)
    ax.set_ylim(68, 102)
    ax.set_ylabel("weight (kg)")
    ax.set_title(f"errors: A {errors[0]:g} kg, B {errors[1]:g} kg")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def running_mean_figure(means, w_true, sigma):
    """Fig. B2.1: running means (``means[distribution]``) against ``n``, the truth +- 2 sigma / sqrt(n)."""
    colors = {"uniform": plots.COLORS["reading"], "gaussian": plots.COLORS["prediction"]}
    n = np.arange(1, len(next(iter(means.values()))) + 1)
    fig, ax = plots.new_figure(width=6.4, height=3.4)
    for dist, mean in means.items():
        ax.plot(n, mean, color=colors[dist], lw=1, label=f"running mean, {dist} error")
    ax.fill_between(n, w_true - 2 * sigma / np.sqrt(n), w_true + 2 * sigma / np.sqrt(n), color="0.8",
                    label=r"true $\pm 2\sigma/\sqrt{n}$")
    ax.set_xscale("log")
    ax.set_ylim(w_true - 4, w_true + 4)
    ax.set_xlabel("number of readings n")
    ax.set_ylabel("mean reading (kg)")
    ax.legend(fontsize=8)
    return fig


def paths_figure(days, z, e, paths, lines, example, ls_line):
    """Fig. 2.2: admissible weight paths through three days of readings, the steepest lines, least squares."""
    fig, ax = plots.new_figure(width=5.6, height=3.6)
    for i, path in enumerate(paths):
        plots.plot_track(ax, days, path, "hypothesis", label="admissible paths" if i == 0 else None)
    for (a, b), what in zip(lines, ("steepest loss", "steepest gain")):
        plots.plot_track(ax, days, a + b * days, "hypothesis", ls="--", lw=1.5, label=f"{what}: {b:+.1f} kg/day")
    ax.plot(example["day"], example["weight"], "--", color=plots.COLORS["hypothesis"], lw=2,
            label=f"the thesis's example: {example['weight'][0]:g} to {example['weight'][-1]:g} kg")
    plots.plot_readings(ax, days, z, error=e, label="readings $z_k$")
    a_ls, b_ls = ls_line
    plots.plot_track(ax, days, a_ls + b_ls * days, "truth", label=r"estimate $\hat{x}_k$ (least squares)")
    ax.set_xticks(days)
    ax.set_xlabel("day $k$")
    ax.set_ylabel("weight (kg)")
    ax.legend(fontsize=7, loc="upper center", ncols=2)
    ax.set_ylim(68, 104)
    return fig


def readings_figure(days, z, error, hypothesis, label):
    """Figs. 2.3a-b: the twelve readings with error bars and one hypothesis for the weight."""
    fig, ax = plots.new_figure(width=5.6, height=3.4)
    plots.plot_readings(ax, days, z, error=error, label=f"readings, $\\pm${error:g} kg")
    plots.plot_track(ax, days, hypothesis, "hypothesis", ls="--", lw=2, label=label)
    ax.set_xlabel("day")
    ax.set_ylabel("weight (kg)")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def step_figure(first, reading, prediction, estimate):
    """Fig. 2.4: one predict-correct step: estimate, prediction, reading, residual, new estimate."""
    fig, ax = plots.new_figure(width=5.6, height=3.8)
    ax.plot([0], [first], "s", color=plots.COLORS["estimate"], ms=8, label=r"estimate $\hat{x}_0$ (day 0)")
    ax.plot([0, 1], [first, prediction], ":", color=plots.COLORS["prediction"])
    ax.plot([1], [prediction], "v", color=plots.COLORS["prediction"], ms=9,
            label=rf"prediction $\bar{{x}}_1$ = {prediction:.1f} kg")
    ax.plot([1], [reading], "o", color=plots.COLORS["reading"], ms=8, label=f"reading $z_1$ = {reading:.1f} kg")
    ax.vlines(1.0, prediction, reading, color=plots.COLORS["residual"], lw=2, label=r"residual $z_1 - \bar{x}_1$")
    ax.plot([1], [estimate], "*", color="tab:green", ms=14, label=rf"new estimate $\hat{{x}}_1$ = {estimate:.2f} kg")
    share = (estimate - prediction) / (reading - prediction) if reading != prediction else 0.0
    ax.annotate(rf"$\hat{{x}}_1 = \bar{{x}}_1 + {share:.2g}\,(z_1 - \bar{{x}}_1)$", (1, estimate), xytext=(14, 0),
                textcoords="offset points", va="center", fontsize=9)
    ax.set_xticks([0, 1], ["day 0", "day 1"])
    ax.set_xlabel("time")
    ax.set_xlim(-0.4, 2.1)
    ax.set_ylabel("weight (kg)")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def gh_run_figure(days, z, x0, result, truth_day0, gain_book, gain_printed, title):
    """Figs. 2.5a-c: readings, the g-h filter's estimates and predictions, the truth (1 lb/day) and as printed."""
    fig, ax = plots.new_figure(width=6.0, height=3.6)
    plots.plot_readings(ax, days, z, label="readings", color="0.45")
    d_all = np.concatenate([[0.0], days])
    plots.plot_track(ax, d_all, np.concatenate([[x0], result.estimates]), "estimate", label="filter estimate")
    plots.plot_track(ax, days, result.predictions, "prediction", label="prediction")
    plots.plot_track(ax, d_all, truth_day0 + gain_book * d_all, "truth", label="true weight (1 lb/day)")
    ax.plot(d_all, truth_day0 + gain_printed * d_all, "--", color="0.6", lw=1, label="truth as printed (1 kg/day)")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("day $k$")
    ax.set_ylabel("weight (kg)")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def stability_figure(G, H, rho, points):
    """Fig. B2.2: the spectral radius of (I - KH)F over the (g, h) plane, its unit contour, the triangle, ``points``."""
    fig, ax = plots.new_figure(width=5.2, height=4.0)
    cs = ax.contourf(G, H, np.minimum(rho, 1.5), levels=np.linspace(0, 1.5, 16), cmap="viridis")
    ax.contour(G, H, rho, levels=[1.0], colors="black", linewidths=2)
    ax.plot([0, 2, 0, 0], [0, 0, 4, 0], "r--", lw=1.2, label=r"$0 < g < 2,\ 0 < h < 4 - 2g$")
    at = {}  # figures run with the same gains share one dot (Figs. 2.5a and 2.5b)
    for name, gh_pair in points.items():
        at.setdefault(tuple(float(v) for v in gh_pair), []).append(name)
    for (g, h), names in at.items():
        ax.plot(g, h, "o", ms=7, mec="black", label=("Figs. " if len(names) > 1 else "Fig. ") + ", ".join(names))
    fig.colorbar(cs, label=r"spectral radius of $(I - KH)F$ (clipped at 1.5)")
    ax.set_xlabel("gain $g$ (level)")
    ax.set_ylabel("gain $h$ (rate)")
    handles, _ = ax.get_legend_handles_labels()
    unit = Line2D([], [], color="black", lw=2, label="spectral radius = 1")
    ax.legend(handles=[unit, *handles], fontsize=8, loc="upper right")
    return fig
