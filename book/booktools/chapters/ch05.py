"""Chapter 5's figures: the identification of A and C, the ALS estimates of Q and R, and ICM against DCM.

Each function draws one figure from the chapter's Monte-Carlo results and returns it for
:func:`booktools.figures.show_figure`. ``runs`` is always ``{N: {name: array over replicas}}``
(:func:`ddfilter_lite.comparison.paired.columns` of the replicas of one sample size).
"""

from __future__ import annotations

import re

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator, NullFormatter

from booktools import plots

__all__ = ["identification_figure", "als_figure", "constraint_figure", "correlation_variance_figure",
           "variance_ratio_rows", "one_based", "regression_noise_covariance", "output_noise_covariance",
           "mean_with_batch_error"]

# a package element name, "Q[0,1]": the matrix letter and two indices from zero
_ELEMENT = re.compile(r"\b([A-Za-z]+)\[(\d+),\s*(\d+)\]")


def _by_size(runs, name):
    return {n: runs[n][name] for n in runs}


def identification_figure(ident, truth, limit):
    """Fig. B5.1: LS and IV estimates of A and C against N; ``truth`` and ``limit`` (5.8d) by matrix name."""
    fig, axes = plots.new_figure(1, 2, width=3.4, height=3.0)
    for ax, name in zip(axes[0], ("A", "C")):
        plots.errorbars_by_size(ax, _by_size(ident, f"{name}_LS"), shift=0.97, color=plots.COLORS["prediction"],
                                label="least squares (5.8)/(5.16)")
        plots.errorbars_by_size(ax, _by_size(ident, f"{name}_IV"), shift=1.03, color=plots.COLORS["estimate"],
                                label="instrumental variable (5.11)/(5.19)")
        ax.axhline(truth[name], color="black", lw=1, label="truth")
        ax.axhline(limit[name], color=plots.COLORS["prediction"], ls=":", lw=1, label="LS limit from (5.8d)")
        ax.set_title(rf"estimates of ${name}$ (mean $\pm$ 2 s.e.)", fontsize=9)
        ax.set_ylabel(rf"$\hat{{{name}}}$")
    fig.tight_layout()
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=9, loc="upper center", ncols=2,
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    return fig


def als_figure(als_runs, truth):
    """Fig. B5.2: ALS estimates of Q and R against N, three variants; ``truth`` = {"Q": .., "R": ..}."""
    fig, axes = plots.new_figure(1, 2, width=3.4, height=3.0)
    variants = (("true_ls", "unconstrained, true $A$, $C$", "0.3", 0.95),
                ("iv_ls", r"unconstrained, $\hat{A}_{IV}$, $\hat{C}_{IV}$", plots.COLORS["estimate"], 1.0),
                ("constrained", r"constrained (5.44), $\hat{A}_{IV}$, $\hat{C}_{IV}$", plots.COLORS["prediction"], 1.05))
    for ax, name in zip(axes[0], ("Q", "R")):
        for variant, label, color, shift in variants:
            plots.errorbars_by_size(ax, _by_size(als_runs, f"{name}_{variant}"), shift=shift, color=color, label=label)
        ax.axhline(truth[name], color="black", lw=1, label="truth")
        ax.set_title(rf"ALS estimates of ${name}$ (mean $\pm$ 2 s.e.)", fontsize=9)
        ax.set_ylabel(rf"$\hat{{{name}}}$")
    fig.tight_layout()
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=9, loc="upper center", ncols=2,
               bbox_to_anchor=(0.5, 0.0), frameon=False)
    return fig


def constraint_figure(e, truth, title):
    """Fig. B5.3: unconstrained and constrained (Q, R) estimates of one sample size, negatives joined to their projection."""
    fig, ax = plots.new_figure(width=5.0, height=4.0)
    ax.scatter(e["Q_iv_ls"], e["R_iv_ls"], s=10, color="0.6", label="unconstrained (5.42)")
    ax.scatter(e["Q_constrained"], e["R_constrained"], s=10, color=plots.COLORS["prediction"], label="constrained (5.44)")
    for q_ls, r_ls, q_c, r_c in zip(e["Q_iv_ls"], e["R_iv_ls"], e["Q_constrained"], e["R_constrained"]):
        if q_ls < 0 or r_ls < 0:
            ax.plot([q_ls, q_c], [r_ls, r_c], color=plots.COLORS["prediction"], lw=0.5, alpha=0.5)
    ax.axvline(0, color="black", lw=0.8)
    ax.axhline(0, color="black", lw=0.8)
    ax.plot(truth["Q"], truth["R"], "k*", ms=14, label="truth")
    ax.set_xlabel(r"estimate $\hat{Q}$")
    ax.set_ylabel(r"estimate $\hat{R}$")
    # at most five ticks a side: with the default count, the small estimates of some seeds
    # (ticks 0.0000, 0.0025, ...) gave labels wider than their spacing
    ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    return fig


def correlation_variance_figure(studies, methods=("ICM", "DCM (ALS, 5.42)")):
    """Fig. B5.4: variance of each free element of Q and R against N, ICM (solid) and DCM (dashed), one panel per
    example; ``studies`` maps an example's name to its
    :class:`~ddfilter_lite.comparison.correlation_methods.CorrelationStudy`."""
    ncols = min(2, len(studies))
    nrows = -(-len(studies) // ncols)
    fig, axes = plots.new_figure(nrows, ncols, width=3.3, height=3.0)
    axes = np.atleast_1d(axes).ravel()
    for ax, (name, st) in zip(axes, studies.items()):
        sizes = list(st.sizes)
        for j, element in enumerate(st.names):
            color = f"C{j}"
            for meth, style, marker in zip(methods, ("-", "--"), ("o", "x")):
                var = [st.variance(meth, n)[j] for n in sizes]
                ax.loglog(sizes, var, ls=style, marker=marker, color=color, ms=5, lw=1,
                          label=_element_label(element) if meth == methods[0] else None)
        ax.set_xticks(sizes, [str(n) for n in sizes])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("record length $N$")
        ax.set_ylabel("variance over the replicas")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7, ncol=3, loc="best", handlelength=1.2, columnspacing=0.8)  # colour: the element
    for ax in axes[len(studies):]:
        ax.set_visible(False)
    fig.tight_layout()
    methods_legend = [Line2D([], [], color="0.3", ls=style, marker=marker, ms=5, lw=1, label=meth)
                      for meth, style, marker in zip(methods, ("-", "--"), ("o", "x"))]
    fig.legend(handles=methods_legend, fontsize=9, loc="upper center", ncols=2, bbox_to_anchor=(0.5, 0.0),
               frameon=False)
    return fig


def _element_label(name):
    """``"Q[0,1]"`` -> ``"$Q_{12}$"`` (indices from 1, as in the text); any other name unchanged."""
    return one_based(name, math=True) if _ELEMENT.fullmatch(name) else name


def one_based(text, math=False):
    """Every package element name in ``text`` (``"Q[0,1]"``, indices from zero) written with the thesis's
    indices from one: ``"Q_12"``, or ``"$Q_{12}$"`` with ``math``; the rest of ``text`` unchanged.

    The package names the free elements of ``Q`` and ``R`` as Python indexes them
    (:func:`ddfilter_lite.standard.covariance.structure_basis`); the book's prose, tables and figures
    count from one, as the thesis does.

    Examples
    --------
    >>> one_based("not determined by the data: Q[0,0], Q[1,2]; R[0,0] is")
    'not determined by the data: Q_11, Q_23; R_11 is'
    >>> one_based("Q[0,1]", math=True)
    '$Q_{12}$'
    """
    def name(m):
        i, j = int(m.group(2)) + 1, int(m.group(3)) + 1
        return f"${m.group(1)}_{{{i}{j}}}$" if math else f"{m.group(1)}_{i}{j}"

    return _ELEMENT.sub(name, str(text))


def variance_ratio_rows(studies, sizes):
    """Rows of the ICM-against-DCM table: example, element (indices from one, :func:`one_based`), truth, then
    ``ratio [low, high]`` per size.

    ``studies`` maps an example's name to its
    :class:`~ddfilter_lite.comparison.correlation_methods.CorrelationStudy`. Each bootstrap
    interval (:meth:`~ddfilter_lite.comparison.correlation_methods.CorrelationStudy.variance_ratio_interval`)
    is computed once per example and size, for all its elements together.
    """
    rows = []
    for name, st in studies.items():
        ratio = {n: st.variance_ratio(n) for n in sizes}
        interval = {n: st.variance_ratio_interval(n) for n in sizes}
        for j, element in enumerate(st.names):
            rows.append((name, one_based(element), f"{st.truth[j]:g}",
                         *(f"{ratio[n][j]:.3f} [{interval[n][0][j]:.3f}, {interval[n][1][j]:.3f}]" for n in sizes)))
    return rows


def regression_noise_covariance(A, Q, Sigma_e):
    """The covariance (5.5d) of the noise :math:`\\eta_k = e_{k+1} - A e_k + w_k` of the regression (5.3):
    :math:`\\Sigma_\\eta = \\Sigma_e + A \\Sigma_e A^\\top + Q` (white, mutually independent ``e`` and ``w``).

    Examples
    --------
    >>> float(regression_noise_covariance([[0.8]], [[0.01]], [[0.04]])[0, 0])
    0.0756
    """
    A, Q, S = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, Q, Sigma_e))
    if not (A.shape == Q.shape == S.shape and A.shape[0] == A.shape[1]):
        raise ValueError(f"A, Q and Sigma_e must be square of one size; got {A.shape}, {Q.shape}, {S.shape}")
    return S + A @ S @ A.T + Q


def output_noise_covariance(C, R, Sigma_e):
    """The covariance (5.14d) of the noise :math:`\\kappa_k = v_k - C e_k` of the output regression (5.12):
    :math:`\\Sigma_\\kappa = C \\Sigma_e C^\\top + R` (``v`` and ``e`` white and independent).

    Examples
    --------
    >>> round(float(output_noise_covariance([[3.0]], [[0.1]], [[0.04]])[0, 0]), 12)
    0.46
    """
    C, R, S = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (C, R, Sigma_e))
    if not (S.shape[0] == S.shape[1] == C.shape[1] and R.shape == (C.shape[0], C.shape[0])):
        raise ValueError(f"need C (ny, nx), R (ny, ny), Sigma_e (nx, nx); got {C.shape}, {R.shape}, {S.shape}")
    return C @ S @ C.T + R


def mean_with_batch_error(x, n_batches=100):
    """The mean of a long, serially dependent series with its standard error by batch means: the series cut into
    ``n_batches`` consecutive batches, the error the standard deviation of the batch means over
    :math:`\\sqrt{n_{batches}}` (valid when a batch is much longer than the series' correlation time).

    Returns
    -------
    dict
        ``mean``, ``se``, ``n`` (samples used: a multiple of ``n_batches``), ``n_batches``.

    Examples
    --------
    >>> d = mean_with_batch_error(np.arange(1000.0) % 2, n_batches=10)
    >>> d["mean"], d["se"], d["n"]
    (0.5, 0.0, 1000)
    """
    x = np.asarray(x, dtype=float).ravel()
    b = int(n_batches)
    if b < 2 or x.size < 2 * b or not np.all(np.isfinite(x)):
        raise ValueError(f"need finite values, at least two per batch and n_batches >= 2; got {x.size} values, "
                         f"{n_batches} batches")
    m = x.size // b
    means = x[: m * b].reshape(b, m).mean(axis=1)
    return {"mean": float(means.mean()), "se": float(means.std(ddof=1) / np.sqrt(b)), "n": m * b, "n_batches": b}
