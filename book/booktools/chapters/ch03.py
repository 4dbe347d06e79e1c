"""Chapter 3's figures: the checks of the propagated moments (Fig. B3.1), the schemes of the Bayesian
network and of the Kalman recursion (Figs. 3.1, 3.3), the grid posterior (Fig. 3.2), the convergence
to the steady state (Fig. B3.2) and the whiteness of the innovations (Fig. B3.3); Table 3.1 with every
density computed twice (:func:`table_3_1_rows`)."""

from __future__ import annotations

import numpy as np
from matplotlib.lines import Line2D

from booktools import diagrams, plots
from ddfilter_lite.foundations.densities import brute_force_density, table_3_1

__all__ = ["moments_figure", "network_figure", "posterior_figure", "recursion_figure", "convergence_figure",
           "whiteness_figure", "TABLE_3_1_HOW", "table_3_1_rows"]

TABLE_3_1_HOW = {
    "marginal filtering": "Kalman filter on y_0..y_k",
    "joint filtering": "RTS smoother on y_0..y_k, joint covariance of x_0..x_k",
    "prediction": "filter at k, one time update (3.57)",
    "fixed-step prediction": "filter at k, T time updates (3.15), (3.18d)",
    "marginal smoothing": "RTS smoother on the whole record",
    "joint smoothing": "RTS smoother on the whole record, joint covariance of x_0..x_k",
    "fixed-lag smoothing": "RTS smoother on y_0..y_k, joint covariance of the window",
}
"""How :func:`ddfilter_lite.foundations.densities.table_3_1` computes each row of Table 3.1 by recursion."""


def table_3_1_rows(model, y, u, *, k, T, lag):
    """Table 3.1 computed: per density, the recursion and its largest difference from brute force.

    Each density of :func:`~ddfilter_lite.foundations.densities.table_3_1` is compared with
    :func:`~ddfilter_lite.foundations.densities.brute_force_density` (conditioning of the
    stacked Gaussian on the same outputs).

    Returns
    -------
    rows : list of tuple
        ``(aim, density, states, given, how, max |mean diff|, max |cov diff|)``.
    worst : dict
        ``"mean"`` and ``"cov"``: the largest differences over all rows.
    """
    rows = []
    for d in table_3_1(model, y, u, k=k, T=T, lag=lag):
        mean, cov = brute_force_density(model, y, u, d.times, d.given)
        rows.append((d.aim, d.pdf, f"x_{d.times[0]}" + (f"..x_{d.times[-1]}" if len(d.times) > 1 else ""),
                     f"y_0..y_{d.given}", TABLE_3_1_HOW[d.aim],
                     float(np.max(np.abs(d.mean - mean))), float(np.max(np.abs(d.cov - cov)))))
    return rows, {"mean": max(r[5] for r in rows), "cov": max(r[6] for r in rows)}


def moments_figure(theory, sample_mean, sample_P):
    """Fig. B3.1: means (3.15) and variances (3.18d) per state, formula as lines, sample as dots."""
    n_steps, nx = theory["x_mean"].shape
    fig, axes = plots.new_figure(1, 2, width=3.4, height=3.0)
    k_axis = np.arange(n_steps)
    for i in range(nx):
        axes[0, 0].plot(k_axis, theory["x_mean"][:, i], color=f"C{i}", label=f"state {i + 1}")
        axes[0, 0].plot(k_axis, sample_mean[:, i], "o", color=f"C{i}", ms=3)
        axes[0, 1].plot(k_axis, theory["P"][:, i, i], color=f"C{i}", label=f"state {i + 1}")
        axes[0, 1].plot(k_axis, sample_P[:, i, i], "o", color=f"C{i}", ms=3)
    axes[0, 0].set_title(r"means: (3.15) against the sample", fontsize=9)
    axes[0, 1].set_title(r"variances: (3.18d) against the sample", fontsize=9)
    axes[0, 0].set_ylabel(r"mean of $x_k^i$")
    axes[0, 1].set_ylabel(r"variance of $x_k^i$")
    for ax in axes[0]:
        ax.set_xlabel("time step $k$")
    handles = [Line2D([], [], color="0.3", label="formula"), Line2D([], [], ls="none", marker="o", ms=3,
                                                                      color="0.3", label="sample")]
    handles += axes[0, 1].get_legend_handles_labels()[0]
    fig.tight_layout()
    fig.legend(handles=handles, fontsize=9, loc="upper center", ncols=len(handles), bbox_to_anchor=(0.5, 0.0),
               frameon=False)
    return fig


def network_figure(n_steps=5):
    """Fig. 3.1: the hidden Markov chain and its observations as a Bayesian network."""
    fig, ax = plots.new_figure(width=6.4, height=2.6)
    ax.grid(False)
    diagrams.bayesian_network(ax, n_steps=n_steps)
    ax.text(-0.45, 1.75, r"hidden: $f(x_{k+1}\mid x_k)$", fontsize=9)
    ax.text(-0.45, -0.55, r"observed: $g(y_k\mid x_k)$", fontsize=9)
    return fig


def posterior_figure(grid, dens, x_true, y):
    """Fig. 3.2: prior, scaled likelihood and posterior on the grid for the first three steps."""
    fig, axes = plots.new_figure(1, 3, width=2.3, height=2.6, sharey=True)
    for j, k in enumerate((0, 1, 2)):
        ax = axes[0, j]
        lik = dens.likelihood[k] / (dens.likelihood[k].sum() * (grid[1] - grid[0]))
        ax.plot(grid, dens.prior[k], color=plots.COLORS["prediction"], label=r"prior $p(x_k\mid Y_{k-1})$")
        ax.plot(grid, lik, ":", color="0.4", label=r"likelihood $g(y_k\mid x_k)$ (scaled)")
        ax.fill_between(grid, dens.posterior[k], color=plots.COLORS["estimate"], alpha=0.35,
                        label=r"posterior $p(x_k\mid Y_k)$")
        ax.axvline(x_true[k], color="black", lw=0.8, label="true state" if j == 0 else None)
        ax.set_xlim(-7, 7)
        ax.set_title(f"$k = {k}$: reading $y_k$ = {y[k]:.2f}", fontsize=9)
        ax.set_xlabel("state $x_k$")
    axes[0, 0].set_ylabel("density")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), fontsize=8, loc="lower center", ncols=2,
               bbox_to_anchor=(0.5, -0.16), frameon=False)
    fig.tight_layout()
    return fig


def recursion_figure():
    """Fig. 3.3: initialize, then correct with each reading and predict, in a loop."""
    fig, ax = plots.new_figure(width=7.6, height=3.8)
    ax.grid(False)
    diagrams.draw_box(ax, (-0.7, 2.2), "initialize\n" + r"$x_{0|-1} = \bar{x}_0$" + "\n" + r"$P_{0|-1} = P_0$",
                      width=2.6, height=1.3)
    diagrams.draw_box(ax, (4.4, 2.2), "correct (3.52)-(3.55)\n" + r"$K_k = P_{k|k-1}C^\top S_k^{-1}$" + "\n"
                      + r"$x_{k|k} = x_{k|k-1} + K_k e_k$" + "\n" + r"$P_{k|k} = P_{k|k-1} - K_k S_k K_k^\top$",
                      width=4.2, height=1.8, color="#e3f2e1")
    diagrams.draw_box(ax, (4.4, -0.8), "predict (3.57)\n" + r"$x_{k+1|k} = A x_{k|k} + B u_k$" + "\n"
                      + r"$P_{k+1|k} = A P_{k|k} A^\top + GQG^\top$", width=4.2, height=1.5, color="#fbe9e7")
    diagrams.draw_arrow(ax, (0.7, 2.2), (2.2, 2.2), shrink=2)
    diagrams.draw_arrow(ax, (6.3, 1.2), (6.3, 0.0), rad=-0.7, shrink=2)
    diagrams.draw_arrow(ax, (2.5, 0.0), (2.5, 1.2), rad=-0.7, shrink=2)
    ax.text(1.1, 0.6, r"$k \leftarrow k+1$", ha="center", fontsize=9)
    diagrams.draw_box(ax, (9.8, 2.2), "reading $y_k$", width=1.9, height=0.7, color="white")
    diagrams.draw_arrow(ax, (8.8, 2.2), (6.6, 2.2), shrink=2)
    diagrams.draw_box(ax, (9.8, 0.5), "estimate\n" + r"$x_{k|k}$, $P_{k|k}$", width=1.9, height=1.0, color="white")
    diagrams.draw_arrow(ax, (6.6, 1.6), (8.8, 0.6), shrink=2)
    ax.set_xlim(-2.2, 11.0)
    ax.set_ylim(-1.8, 3.4)
    ax.axis("off")
    return fig


def convergence_figure(gap_P, gap_K):
    """Fig. B3.2: relative distance of P(k|k-1) and K(k) from their steady-state values."""
    fig, ax = plots.new_figure(width=5.6, height=3.2)
    ax.semilogy(gap_P, label=r"$\|P_{k|k-1} - P_\infty\| / \|P_\infty\|$")
    ax.semilogy(gap_K, label=r"$\|K_k - K_\infty\| / \|K_\infty\|$")
    ax.set_xlabel("time step $k$")
    ax.set_ylabel("relative distance")
    ax.legend(fontsize=9)
    return fig


def whiteness_figure(tests):
    """Fig. B3.3: autocorrelations of the standardized innovations per filter, with the 95 % bounds."""
    fig, axes = plots.new_figure(1, len(tests), width=3.3, height=2.8, sharey=True)
    for ax, (name, t) in zip(axes[0], tests.items()):
        lags = np.arange(1, t.acf.shape[0])
        for i in range(t.acf.shape[1]):
            ax.vlines(lags + 0.2 * i, 0, t.acf[1:, i], color=f"C{i}", lw=2, label=f"innovation {i + 1}")
        ax.axhspan(-t.bound, t.bound, color="0.85", label="95 % bounds")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("lag")
    axes[0, 0].set_ylabel("autocorrelation")
    axes[0, 0].legend(fontsize=8)
    return fig
