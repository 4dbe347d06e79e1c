"""Chapter 7's figures: the Monte-Carlo comparisons of the univariate and multivariate examples and the sweeps.

Every figure function takes the stored results (:class:`ddfilter_lite.comparison.montecarlo.ExperimentResults`,
by experiment name where there are several) and returns the figure for
:func:`booktools.figures.show_figure`. The residual analyses of Section 7.2.2 over replicas
(:func:`residual_outside_multivariate`, :func:`multivariate_residual_shares`, :func:`residual_share_evidence`) live
here too: they fit no replica that is stored, so keeping them out of the science package leaves the stored
replicas' fingerprint as it is.
"""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import NullFormatter

from booktools import plots
from booktools.report import and_list, interval_text, markdown_table, quantile_text, zero_side
from ddfilter_lite.comparison.paired import paired_difference
from ddfilter_lite.foundations.kalman import steady_state_kalman

__all__ = ["FOUR", "DATA_DRIVEN", "QHAT", "sweep_losses", "sweep_table", "sweep_summary", "MIN_PAIRS",
           "sweep_paired", "interval_sides", "paired_interval_text", "at_sizes", "sides_phrase", "overlap_phrase",
           "count_of_sizes", "behind_ahead", "matrix_figure",
           "theta_figure", "fit_figure", "norms_figure", "element_figure", "state_fit_figure", "input_figure",
           "sweep_figure", "summary_table_rows", "estimate_table_rows", "residual_outside_multivariate",
           "multivariate_residual_shares", "residual_share_evidence"]

#: The four solutions of Section 7.1.3, in the thesis's order (ARX is reported apart).
FOUR = ["Baseline", "Standard QR", "Standard QhatRhat", "Direct"]
#: The three data-driven solutions of the four (all but the Baseline), in the same order.
DATA_DRIVEN = FOUR[1:]
#: The solution whose A, C, Q, R estimates are stored (the Standard QR solution reuses A and C).
QHAT = "Standard QhatRhat"
#: The fewest finite pairs :func:`ddfilter_lite.comparison.paired.paired_difference` takes.
MIN_PAIRS = 6


#: The truth in a boxplot figure: the dashed blue (Baseline) line of :func:`booktools.plots.boxplot_by_solution`.
_TRUTH = Line2D([], [], color=plots.SOLUTION_COLORS["Baseline"], ls="--", lw=1.6, label="truth (Baseline)")


def _solution_handles(solutions, *extra):
    """Legend handles: one coloured patch per solution (named as maths), then ``extra`` artists."""
    return [Patch(facecolor=plots.SOLUTION_COLORS[s], alpha=0.75, label=plots.solution_label(s)) for s in solutions] + [
        *extra]


def _finite(values):
    v = np.asarray(values, dtype=float).ravel()
    return v[np.isfinite(v)]


def summary_table_rows(results, solutions, component=0):
    """Per solution, as printed: median fit, quartiles, 5 % quantile and failed replicas.

    Each quantile is printed to its own sampling error (:func:`booktools.report.quantile_text`):
    a digit finer than that is set by the draw, and where fits are ill-conditioned by the
    machine's BLAS kernels, so it is not printed (issue 23's cross-kernel check). The numbers
    are those of :func:`ddfilter_lite.comparison.paired.summary_rows`.
    """
    rows = []
    for j, sol in enumerate(results.solutions):
        if sol not in solutions:
            continue
        fit = _finite(results.fit(sol)[:, component])
        q = {p: quantile_text(fit, p) for p in (0.05, 0.25, 0.5, 0.75)}
        rows.append((sol, q[0.5], f"{q[0.25]} .. {q[0.75]}", q[0.05], int(results.failed[:, j].sum())))
    return rows


def estimate_table_rows(res, truth, keys=("A", "C", "Q", "R")):
    """Per element of the stored estimates: truth, median, quartiles, share at zero (Q, R), as printed.

    Quantiles to their sampling error (:func:`summary_table_rows`); an estimate counts as at zero
    below 1e-7 in magnitude.
    """
    rows = []
    for key in keys:
        true_m = getattr(truth, key)
        for idx in np.ndindex(true_m.shape):
            v = _finite(res.arrays[key][(slice(None),) + idx])
            q = {p: quantile_text(v, p) for p in (0.25, 0.5, 0.75)}
            at_zero = f"{np.mean(np.abs(v) < 1e-7) * 100:.0f} %" if key in ("Q", "R") else "-"
            rows.append((f"{key}{list(idx)}", f"{true_m[idx]:.4f}", q[0.5], f"{q[0.25]} .. {q[0.75]}", at_zero))
    return rows


def matrix_figure(results, specs, names):
    """Figs. 7.1/7.2: boxplots of the identified A, C, Q, R per experiment, with the truth dashed."""
    fig, axes = plots.new_figure(2, 2, width=3.3, height=2.6)
    for ax, key in zip(axes.flat, ("A", "C", "Q", "R")):
        groups = [{QHAT: results[n].arrays[key][:, 0, 0]} for n in names]
        truths = [getattr(specs[n].model, key)[0, 0] for n in names]
        plots.boxplot_by_solution(ax, groups, [QHAT], truth=truths, group_labels=names)
        ax.set_ylabel(rf"$\hat{{{key}}}$")
        ax.set_xlabel("experiment")
    fig.tight_layout()
    fig.legend(handles=_solution_handles([QHAT], _TRUTH), fontsize=9, loc="upper center", ncols=2,
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    return fig


def theta_figure(results, specs, names):
    """Figs. 7.3/7.4: boxplots of the two filter parameters per experiment, with the Kalman filter's theta_0."""
    fig, axes = plots.new_figure(1, 2, width=3.4, height=3.0)
    for j, ax in enumerate(axes[0]):
        groups = [{s: results[n].theta(s)[:, j] for s in DATA_DRIVEN} for n in names]
        th0 = [steady_state_kalman(specs[n].model).filter.theta[0, j] for n in names]
        plots.boxplot_by_solution(ax, groups, DATA_DRIVEN, truth=th0, group_labels=names)
        ax.set_ylabel([r"$\theta_1 = A^{[1]}$", r"$\theta_2 = B_y^{[0]}$"][j])
        ax.set_xlabel("experiment")
    fig.tight_layout()
    truth = Line2D([], [], color=plots.SOLUTION_COLORS["Baseline"], ls="--", lw=1.6,
                   label=r"$\theta_0$ (Baseline: the Kalman filter)")
    fig.legend(handles=_solution_handles(DATA_DRIVEN, truth), fontsize=9, loc="upper center", ncols=2,
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    return fig


def fit_figure(results, names):
    """Figs. 7.7/7.8: boxplots of the NRMSE fit of the four solutions per experiment."""
    fig, ax = plots.new_figure(width=min(6.4, 2.4 + 1.0 * len(names)), height=3.4)
    groups = [{s: results[n].fit(s)[:, 0] for s in FOUR} for n in names]
    lo = min(np.nanpercentile(g[s], 1) for g in groups for s in FOUR)
    plots.boxplot_by_solution(ax, groups, FOUR, group_labels=names, ylabel="NRMSE fit (%)")
    ax.set_ylim(max(lo - 3, -50), 100)
    ax.set_xlabel("experiment")
    plots.legend_for_solutions(ax, FOUR, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncols=2,
                               frameon=False)
    return fig


def _norm2(M):
    return np.linalg.norm(M, 2) if np.all(np.isfinite(M)) else np.nan


def norms_figure(res, truth):
    """Fig. 7.9: histograms of the spectral norms of the identified A, C, Q, R (multivariate example)."""
    fig, axes = plots.new_figure(2, 2, width=3.3, height=2.5)
    for ax, key in zip(axes.flat, ("A", "C", "Q", "R")):
        vals = np.array([_norm2(M) for M in res.arrays[key]])
        plots.histogram_by_solution(ax, {QHAT: vals}, [QHAT], truth=_norm2(getattr(truth, key)))
        ax.set_xlabel(rf"spectral norm $\|\hat{{{key}}}\|_2$")
        ax.set_ylabel("replicas")
    fig.tight_layout()
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=9, loc="upper center", ncols=2,
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    return fig


def element_figure(res, truth, key):
    """Figs. 7.10-7.13: one histogram per element of the identified matrix ``key``."""
    true_m = getattr(truth, key)
    rows, cols = true_m.shape
    fig, axes = plots.new_figure(rows, cols, width=2.2 if cols > 2 else 3.2, height=1.9, sharey=True)
    axes = np.atleast_2d(axes)
    for i, j in np.ndindex(true_m.shape):
        ax = axes[i, j]
        plots.histogram_by_solution(ax, {QHAT: res.arrays[key][:, i, j]}, [QHAT], truth=true_m[i, j])
        ax.set_xlabel(rf"$\hat{{{key}}}_{{{i + 1}{j + 1}}}$", fontsize=9)
        ax.tick_params(labelsize=8)
        ax.xaxis.get_offset_text().set_fontsize(8)
        if j == 0:
            ax.set_ylabel("replicas", fontsize=9)
    fig.tight_layout()
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=9, loc="upper center", ncols=2,
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    return fig


def state_fit_figure(res, n_states=3):
    """Fig. 7.14: boxplots of the NRMSE fit of the four solutions per state."""
    fig, ax = plots.new_figure(width=6.4, height=3.4)
    groups = [{s: res.fit(s)[:, i] for s in FOUR} for i in range(n_states)]
    plots.boxplot_by_solution(ax, groups, FOUR, group_labels=[f"$x^{i + 1}$" for i in range(n_states)],
                              ylabel="NRMSE fit (%)")
    lo = min(np.nanpercentile(g[s], 2) for g in groups for s in FOUR)
    ax.set_ylim(max(lo - 5, -100), 100)
    ax.set_xlabel("state")
    plots.legend_for_solutions(ax, FOUR, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncols=4,
                               frameon=False)
    return fig


def input_figure(spec):
    """Fig. B7.1: the multisine input, the identification set left of a dashed line."""
    fig, ax = plots.new_figure(width=6.4, height=2.4)
    ax.plot(spec.u[:, 0], lw=0.6)
    ax.axvline(spec.n_id, color="black", ls="--", lw=1)
    ax.set_xlabel("time step $k$")
    ax.set_ylabel("input $u_k$")
    ax.set_title("multisine input: identification set left of the dashed line, validation right", fontsize=9)
    return fig


def sweep_figure(out, component_mean, title, ylim=None):
    """Figs. B7.3/B7.4: median and quartiles of the fit of the four solutions against N_ID.

    ``out`` is ``{N_ID: ExperimentResults}``; ``component_mean`` reduces a fit array
    (replicas x states) to one value per replica.
    """
    sizes = sorted(out)
    fig, ax = plots.new_figure(width=6.4, height=4.0)
    for s in FOUR:
        fits = [component_mean(out[n].fit(s)) for n in sizes]
        med = np.array([np.nanmedian(f) for f in fits])
        q1 = np.array([np.nanpercentile(f, 25) for f in fits])
        q3 = np.array([np.nanpercentile(f, 75) for f in fits])
        ax.plot(sizes, med, "o-", color=plots.SOLUTION_COLORS[s], label=plots.solution_label(s))
        ax.fill_between(sizes, q1, q3, color=plots.SOLUTION_COLORS[s], alpha=0.15)
    ax.set_xscale("log")
    ax.set_xticks(sizes, plots.size_labels(sizes, ax))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("identification samples $N_{ID}$")
    ax.set_ylabel("NRMSE fit (%): median, quartiles")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=9)
    if ylim is not None:
        ax.set_ylim(*ylim)
    return fig


def sweep_losses(out, component_mean, solutions=DATA_DRIVEN, reference="Baseline"):
    """``{solution: {N_ID: median loss}}``: the median over replicas of ``reference`` minus ``solution``.

    ``out`` is ``{N_ID: ExperimentResults}`` (:func:`ddfilter_lite.comparison.montecarlo.run_sweep`);
    ``component_mean`` reduces a fit array (replicas x states) to one value per replica. A replica
    where either fit is NaN (a failed solution) is left out.
    """
    return {s: {n: float(np.nanmedian(component_mean(r.fit(reference)) - component_mean(r.fit(s))))
                for n, r in out.items()} for s in solutions}


def sweep_table(out, component_mean):
    """The sweep's table (markdown): the median loss of each data-driven solution against the Baseline per N_ID."""
    loss = sweep_losses(out, component_mean)
    rows = [(n, *(f"{loss[s][n]:.2f}" for s in DATA_DRIVEN)) for n in out]
    return markdown_table(rows, ["N_ID"] + [f"median loss vs Baseline: {s}" for s in DATA_DRIVEN])


def sweep_summary(out):
    """One line per size of a sweep: the experiment, its replicas, the seconds spent and the failures per solution."""
    return "\n".join(f"{r.experiment}: {r.n} replicas in {r.seconds:.1f} s; failures "
                     f"{ {s: int(r.failed[:, j].sum()) for j, s in enumerate(r.solutions)} }" for r in out.values())


def sweep_paired(out, a, b, component_mean):
    """``{N_ID: paired comparison}`` of the fits ``a - b`` at each size of a sweep.

    ``out`` is ``{N_ID: ExperimentResults}``; ``component_mean`` reduces a fit array (replicas x
    states) to one value per replica. Each entry is
    :func:`ddfilter_lite.comparison.paired.paired_difference` (median, 95 % interval ``ci``,
    pairs used ``n``); a size with fewer than :data:`MIN_PAIRS` finite pairs gets only its median
    and ``n``, with ``ci`` None.
    """
    if not out:
        raise ValueError("out must hold at least one size of the sweep")
    result = {}
    for n, r in out.items():
        fa, fb = component_mean(r.fit(a)), component_mean(r.fit(b))
        d = (fa - fb)[np.isfinite(fa) & np.isfinite(fb)]
        result[n] = (paired_difference(fa, fb) if d.size >= MIN_PAIRS else
                     {"median": float(np.median(d)) if d.size else float("nan"), "ci": None, "n": int(d.size)})
    return result


def interval_sides(paired, digits=2):
    """Where zero falls in each interval: ``{"above": [...], "below": [...], "across": [...], "undecided": [...]}``.

    ``paired`` maps a setting to a :func:`sweep_paired` entry (anything with ``"ci"`` = (low,
    high), or None for no interval): its key goes to "above" when the interval lies above zero,
    "below" when below, "across" when it holds zero, "undecided" without one. Keys keep their order.
    The side is decided on the interval as the page prints it, with ``digits`` decimals
    (:func:`booktools.report.zero_side` of the rounded ends): an interval printed ``[-0.00, -0.00]``
    holds zero, it is not below it.
    """
    sides = {"above": [], "below": [], "across": [], "undecided": []}
    for key, d in paired.items():
        if d["ci"] is None:
            sides["undecided"].append(key)
            continue
        try:
            zero_side(d["ci"])      # checks the interval
            lo, hi = (round(float(v), int(digits)) + 0.0 for v in d["ci"])
            side = zero_side((lo, hi))
        except ValueError as exc:
            raise ValueError(f"interval of {key!r}: {exc}") from None
        sides["across" if side == "contains" else side].append(key)
    return sides


def paired_interval_text(d, digits=2, signed=True):
    """A :func:`sweep_paired` entry's interval as ``"[low, high]"`` (:func:`booktools.report.interval_text`), or ``"none (n pairs)"`` without one."""
    if d["ci"] is None:
        return f"none ({d['n']} pairs)"
    return interval_text(d["ci"], digits, signed)


def at_sizes(sizes):
    """``"at no size"``, ``"at size 200"`` or ``"at sizes 400, 800"``: a list of sweep sizes in prose."""
    sizes = list(sizes)
    if not sizes:
        return "at no size"
    return f"at size {sizes[0]}" if len(sizes) == 1 else "at sizes " + ", ".join(map(str, sizes))


def sides_phrase(sides):
    """An :func:`interval_sides` result in prose, naming only the sides that occur.

    "lies above zero at size 100 and holds zero at sizes 200, 400, 800"; sizes without an interval
    read "is missing at size 800 (too few paired replicas)".
    """
    parts = [f"{words} {at_sizes(sides[key])}" for key, words in
             (("above", "lies above zero"), ("below", "lies below zero"), ("across", "holds zero")) if sides[key]]
    if sides["undecided"]:
        parts.append(f"is missing {at_sizes(sides['undecided'])} (too few paired replicas)")
    if not parts:
        raise ValueError("no setting to describe: the sides are all empty")
    return and_list(parts)


def overlap_phrase(first, second):
    """Whether the intervals of two :func:`sweep_paired` entries (two sizes, independent replicas) overlap, in prose.

    It follows "the intervals of the loss at the two sizes": they "overlap" (the change between
    the sizes is not shown to exceed the Monte-Carlo error), "do not overlap" (it does), or
    "cannot be compared" when either size has no interval.
    """
    if first["ci"] is None or second["ci"] is None:
        return "cannot be compared: too few paired replicas give no interval"
    (lo_1, hi_1), (lo_2, hi_2) = first["ci"], second["ci"]
    if lo_1 <= hi_2 and lo_2 <= hi_1:
        return "overlap: the change between them is not shown to exceed the Monte-Carlo error"
    return "do not overlap: the change between them exceeds the Monte-Carlo error"


def count_of_sizes(k, n):
    """How many of a sweep's ``n`` sizes something holds at: ``"every size"``, ``"no size"`` or ``"k of n sizes"``."""
    if not (isinstance(k, (int, np.integer)) and isinstance(n, (int, np.integer))) or not 0 <= k <= n or n < 1:
        raise ValueError(f"need integers 0 <= k <= n and n >= 1; got k = {k!r}, n = {n!r}")
    return "every size" if k == n else "no size" if k == 0 else f"{k} of {n} sizes"


def behind_ahead(behind, ahead, n):
    """Where one solution's interval is behind another's and where ahead, over ``n`` sizes, as prose.

    ``"at every size, never ahead"``, ``"at 3 of 7 sizes, ahead at 1 of 7 sizes"``, ``"at no size,
    ahead at every size"``: it follows "Direct is behind Standard QR (interval below zero)".
    """
    if behind + ahead > n:
        raise ValueError(f"behind ({behind}) and ahead ({ahead}) cannot together exceed the {n} sizes")
    return f"at {count_of_sizes(behind, n)}, " + ("never ahead" if ahead == 0 else f"ahead at {count_of_sizes(ahead, n)}")


def residual_outside_multivariate(experiment, seed, n, max_lag=20, level=0.99, results_dir=None, n_workers=1,
                                  client=None):
    """Which lags leave the bounds of the OE direct filter's residual analysis on the identification sets of the
    first ``n`` replicas of the multivariate ``experiment`` (Section 7.2.2 over replicas, not one record).

    Replica ``i`` uses the ``i``-th generator of ``replica_rngs(seed, n)``, the stream of the page's one-record
    figure (replica 0). The filter's inputs are the output ``y_k`` and the exogenous input ``u_(k-1)``
    (:func:`~ddfilter_lite.comparison.residual_replicas.oe_residual_replica`). With ``results_dir`` the replicas
    are stored and reused (:func:`~ddfilter_lite.comparison.residual_replicas.stacked_replica_rows`); with a Dask
    ``client`` they run on its cluster, else on ``n_workers`` local processes; the arrays are the same either way.

    Returns
    -------
    dict
        ``"auto"``: boolean array (n, n_components, max_lag), lags 1..max_lag of each residual component's
        autocorrelation outside the bounds; ``"cross"``: boolean array (n, n_components, n_inputs, 2 max_lag + 1),
        lags -max_lag..max_lag of its cross-correlation with each input outside (lag 0 never counted: always
        False; a positive lag means the residual comes after the input); ``"failed"``: boolean array (n,), the
        replicas whose OE fit failed (their rows are False and are left out of every count).

    Raises
    ------
    ValueError
        When ``n`` or ``max_lag`` is not positive, or every fit failed.

    Examples
    --------
    >>> from ddfilter_lite.comparison.experiments import aerospace_experiment
    >>> out = residual_outside_multivariate(aerospace_experiment(), [2022, 7], 2, max_lag=4)
    >>> out["auto"].shape, out["cross"].shape, bool(out["cross"][..., 4].any()), out["failed"].tolist()
    ((2, 3, 4), (2, 3, 2, 9), False, [False, False])
    """
    from ddfilter_lite.comparison.residual_replicas import oe_residual_replica, stacked_replica_rows

    n, max_lag = int(n), int(max_lag)
    if n < 1 or max_lag < 1:
        raise ValueError(f"n and max_lag must be positive; got {n} and {max_lag}")
    rows = stacked_replica_rows(f"residuals-{experiment.name}", oe_residual_replica, (experiment, max_lag, float(level)),
                        seed, n, results_dir, n_workers, client)
    out = {key: np.asarray(value, bool) for key, value in rows.items()}
    if out["failed"].all():
        raise ValueError(f"every one of the {n} OE fits failed")
    return out


def multivariate_residual_shares(outside, max_lag):
    """The counts the rows of Section 7.2.2 are judged on, from :func:`residual_outside_multivariate`'s arrays
    (failed fits left out): ``(shows, n)`` pairs.

    ``"e<c>: lag 1"``: replicas whose component ``c`` has its autocorrelation outside at lag 1;
    ``"e<c>: any lag"``: at any lag; ``"e<c>: beyond lag 1"``: at some lag from 2 on; ``"cross, residual before the input"``: replicas with a cross-correlation
    outside at some negative lag (the thesis's "positive lags", the residual before the input);
    ``"cross, residual after the input"``: at some positive lag (Ljung's convention). ``"n_cross_lags"`` is the
    number of lags each cross count looks at (components x inputs x max_lag).

    Examples
    --------
    >>> import numpy as np
    >>> auto = np.zeros((4, 2, 3), bool); auto[:3, 0, 0] = True; auto[0, 1, 2] = True
    >>> cross = np.zeros((4, 2, 1, 7), bool); cross[1, 0, 0, 0] = True; cross[2, 1, 0, 6] = True
    >>> s = multivariate_residual_shares({"auto": auto, "cross": cross, "failed": np.arange(4) == 3}, 3)
    >>> s["e1: lag 1"], s["e2: lag 1"], s["e2: any lag"], s["e2: beyond lag 1"], s["e1: beyond lag 1"]
    ((3, 3), (0, 3), (1, 3), (1, 3), (0, 3))
    >>> s["cross, residual before the input"], s["cross, residual after the input"], s["n_cross_lags"]
    ((1, 3), (1, 3), 6)
    """
    auto, cross = np.asarray(outside["auto"], bool), np.asarray(outside["cross"], bool)
    keep = ~np.asarray(outside.get("failed", np.zeros(auto.shape[0], bool)), bool)
    auto, cross = auto[keep], cross[keep]
    n = int(keep.sum())
    if n < 1:
        raise ValueError("no replica with a fit to count")
    if cross.shape[-1] != 2 * int(max_lag) + 1 or auto.shape[-1] != int(max_lag):
        raise ValueError(f"the arrays do not hold the lags of max_lag = {max_lag}")
    out = {}
    for c in range(auto.shape[1]):
        out[f"e{c + 1}: lag 1"] = (int(auto[:, c, 0].sum()), n)
        out[f"e{c + 1}: any lag"] = (int(auto[:, c].any(axis=1).sum()), n)
        out[f"e{c + 1}: beyond lag 1"] = (int(auto[:, c, 1:].any(axis=1).sum()), n)
    out["cross, residual before the input"] = (int(cross[..., :max_lag].any(axis=(1, 2, 3)).sum()), n)
    out["cross, residual after the input"] = (int(cross[..., max_lag + 1:].any(axis=(1, 2, 3)).sum()), n)
    out["n_cross_lags"] = int(cross.shape[1] * cross.shape[2] * max_lag)
    return out


def residual_share_evidence(outside, keys, chance, max_lag):
    """The evidence of a replica-share rule (:func:`~ddfilter_lite.claims.rules.more_often_than_chance`) from
    :func:`multivariate_residual_shares`: ``{"shows": {key: k}, "n": {key: n}, "chance": chance}`` for the parts
    ``keys``.

    Examples
    --------
    >>> import numpy as np
    >>> auto = np.zeros((4, 2, 3), bool); auto[:3, 0, 0] = True
    >>> out = {"auto": auto, "cross": np.zeros((4, 2, 1, 7), bool), "failed": np.zeros(4, bool)}
    >>> residual_share_evidence(out, ["e1: lag 1"], 0.01, 3)
    {'shows': {'e1: lag 1': 3}, 'n': {'e1: lag 1': 4}, 'chance': 0.01}
    """
    shares = multivariate_residual_shares(outside, max_lag)
    missing = [k for k in keys if k not in shares or k == "n_cross_lags"]
    if missing or not keys:
        raise ValueError(f"unknown parts {missing}; known: {sorted(k for k in shares if k != 'n_cross_lags')}")
    return {"shows": {k: shares[k][0] for k in keys}, "n": {k: shares[k][1] for k in keys}, "chance": float(chance)}
