"""Chapter 4's figures: the schemes of the two paradigms (Figs. 4.1-4.3), the Lorenz attractor
(Fig. 4.4), the direct filter on the validation set (Fig. 4.5) and its network selection (Fig. B4.1);
and the phrase that says where the lag scan repeats a network of the selection table."""

from __future__ import annotations

import numpy as np

from booktools import diagrams, plots

__all__ = ["paradigms_figure", "feedback_figure", "feedback_free_figure", "attractor_figure", "validation_figure",
           "selection_figure", "scan_table_agreement"]


def _scheme(width=7.4, height=3.6):
    fig, ax = plots.new_figure(width=width, height=height)
    ax.grid(False)
    ax.axis("off")
    return fig, ax


def paradigms_figure():
    """Fig. 4.1: the standard (two steps) and the direct (one step) data-driven filter design."""
    fig, ax = _scheme(7.6, 4.2)
    diagrams.draw_box(ax, (3.0, 4.2), "data $(u, y, z)$\nidentification set", width=3.2, height=0.9, color="white")
    diagrams.draw_box(ax, (0.6, 2.4), "system identification\n" + r"$\hat{S} = \mathcal{M}(\hat{\theta}_N)$", width=3.0, height=0.9)
    diagrams.draw_box(ax, (0.6, 0.6), "model-based filter design\n" + r"(Kalman, on $\hat{S}$)", width=3.0, height=0.9)
    diagrams.draw_box(ax, (5.4, 1.5), "direct filter design\n" + r"$\min\ J_N(\theta_{DF})$  (6.7)", width=3.0, height=1.1, color="#efe3f5")
    diagrams.draw_box(ax, (3.0, -1.1), r"filter $\theta = [A^{[1]}, B_y^{[0]}, B_u^{[1]}]$" + "\n(the same form for both)", width=3.6, height=0.9,
                      color="#e3f2e1")
    diagrams.draw_arrow(ax, (2.2, 3.75), (1.0, 2.85), shrink=2)
    diagrams.draw_arrow(ax, (0.6, 1.95), (0.6, 1.05), shrink=2)
    diagrams.draw_arrow(ax, (0.9, 0.15), (2.3, -0.65), shrink=2)
    diagrams.draw_arrow(ax, (3.8, 3.75), (5.0, 2.05), shrink=2)
    diagrams.draw_arrow(ax, (5.2, 0.95), (3.8, -0.65), shrink=2)
    ax.text(0.6, 3.5, "standard: two steps", ha="center", fontsize=9, color=plots.SOLUTION_COLORS["Standard QR"])
    ax.text(5.6, 3.5, "direct: one step", ha="center", fontsize=9, color=plots.SOLUTION_COLORS["Direct"])
    ax.set_xlim(-1.2, 7.2)
    ax.set_ylim(-1.8, 4.9)
    return fig


def feedback_figure():
    """Fig. 4.2: the feedback architecture for estimating the noise covariances."""
    fig, ax = _scheme()
    diagrams.draw_box(ax, (0.0, 1.0), "measurements\n$y_k$", width=2.0, height=0.9, color="white")
    diagrams.draw_box(ax, (3.4, 1.0), "joint (nonlinear) estimator\nof $x_k$ and $Q$, $R$", width=3.4, height=1.1)
    diagrams.draw_box(ax, (7.2, 1.8), r"$\hat{x}_k$", width=1.6, height=0.7, color="white")
    diagrams.draw_box(ax, (7.2, 0.2), r"$\hat{Q}$, $\hat{R}$", width=1.6, height=0.7, color="white")
    diagrams.draw_arrow(ax, (1.0, 1.0), (1.7, 1.0), shrink=2)
    diagrams.draw_arrow(ax, (5.1, 1.3), (6.4, 1.8), shrink=2)
    diagrams.draw_arrow(ax, (5.1, 0.7), (6.4, 0.2), shrink=2)
    diagrams.draw_arrow(ax, (7.2, -0.15), (3.4, 0.45), rad=-0.35, shrink=2)
    ax.text(5.6, -0.75, "feedback: the covariance estimates drive the state estimator", ha="center", fontsize=9)
    ax.set_xlim(-1.2, 8.2)
    ax.set_ylim(-1.1, 2.6)
    return fig


def feedback_free_figure():
    """Fig. 4.3: the feedback-free (correlation) architecture of Section 4.2.4."""
    fig, ax = _scheme()
    diagrams.draw_box(ax, (0.0, 1.0), "measurements\n$y_k$", width=2.0, height=0.9, color="white")
    diagrams.draw_box(ax, (3.0, 1.0), "fixed non-optimal\nfilter (gain $L$)", width=2.6, height=1.0)
    diagrams.draw_box(ax, (6.6, 1.0), "statistics of the\n" + r"innovations $\to \hat{Q}, \hat{R}$", width=3.2, height=1.0)
    diagrams.draw_arrow(ax, (1.0, 1.0), (1.7, 1.0), shrink=2)
    diagrams.draw_arrow(ax, (4.3, 1.0), (5.0, 1.0), text=r"$\varepsilon_k$", shrink=2)
    ax.text(3.3, -0.1, "feedback-free: the estimates never reach the filter", ha="center", fontsize=9)
    ax.set_xlim(-1.2, 8.4)
    ax.set_ylim(-0.6, 2.0)
    return fig


def attractor_figure(x):
    """Fig. 4.4: the simulated Lorenz trajectory ``x`` (N, 3) in state space."""
    fig = plots.new_figure(width=5.5, height=4.5)[0]
    fig.clf()
    ax = fig.add_subplot(projection="3d")
    ax.plot(*x.T, lw=0.3, color=plots.COLORS["reading"])
    ax.set_xlabel("$x^1_k$")
    ax.set_ylabel("$x^2_k$")
    ax.set_zlabel("$x^3_k$")
    return fig


def validation_figure(k, z_true, z_hat, label, window=800):
    """Fig. 4.5: the noise-free ``z`` and the direct filter's estimate over the first ``window`` validation steps."""
    fig, ax = plots.new_figure(width=6.8, height=3.4)
    ax.plot(k, z_true, color="black", lw=0.8, label=r"$z_k = x^2_k x^3_k$ (noise free)")
    ax.plot(k, z_hat, color=plots.COLORS["prediction"], lw=0.8, label=label)
    ax.set_xlim(k[0], k[0] + window)
    ax.set_xlabel("time step $k$ (validation set)")
    ax.set_ylabel("desired variable $z_k$")
    ax.legend(fontsize=9, loc="upper right")
    return fig


def selection_figure(table, thesis_rmse, err):
    """Fig. B4.1: validation RMSE against the neurons ``r`` (``table`` of :func:`select_network`), error histogram."""
    fig, axes = plots.new_figure(1, 2, width=3.4, height=3.0)
    axes[0, 0].plot(list(table), [np.sqrt(v[0]) for v in table.values()], "o-", color=plots.SOLUTION_COLORS["Direct"],
                    label="this run")
    axes[0, 0].set_xlabel("neurons $r$")
    axes[0, 0].set_ylabel("validation RMSE (noisy $z_k$)")
    axes[0, 0].axhline(thesis_rmse, color="black", ls="--", lw=1, label=f"thesis: {thesis_rmse:g}")
    axes[0, 0].legend(fontsize=9)
    axes[0, 1].hist(err, bins=50, color=plots.SOLUTION_COLORS["Direct"], alpha=0.7)
    axes[0, 1].set_xlabel(r"error $\hat{z}_k - x^2_k x^3_k$ (validation)")
    axes[0, 1].set_ylabel("time steps")
    axes[0, 1].set_title(f"mean {err.mean():+.2f}, sd {err.std():.2f}", fontsize=9)
    fig.tight_layout()
    return fig


def scan_table_agreement(scan, table, n_lags):
    """Where the lag scan and the selection table train the same network: the phrase the page glues.

    ``scan`` is :func:`~ddfilter_lite.direct.lorenz.scan_lags`'s rows ``(n, r, RMSE, RMSE
    noise-free)``; ``table`` is :func:`~ddfilter_lite.direct.lorenz.select_network`'s ``r ->
    (validation MSE, report)``, trained with ``n_lags`` lags on the same rows and seed. A network's
    seeded starts depend on the seed and its ``r`` alone, so the scan's row for ``n_lags`` and the
    table's row of its ``r`` are one network, and their RMSEs agree to the two decimals both
    tables print. The phrase names the pair and the RMSE, says that they share none, or gives
    both numbers when they differ (which that seeding rules out).

    Examples
    --------
    >>> scan_table_agreement([(1, 8, 93.1, 90.6), (3, 8, 24.234, 12.8)], {8: (24.234 ** 2, {})}, 3)
    'here n = 3, r = 8: a validation RMSE of 24.23 in both'
    >>> scan_table_agreement([(1, 8, 93.1, 90.6)], {8: (24.234 ** 2, {})}, 3)
    'here they share none'
    >>> scan_table_agreement([(3, 8, 24.5, 12.8)], {8: (24.234 ** 2, {})}, 3)
    'here n = 3, r = 8: 24.50 against 24.23, which that seeding rules out'
    """
    shared = [(n, r, e) for n, r, e, _ in scan if n == n_lags and r in table]
    if not shared:
        return "here they share none"
    n, r, e_scan = shared[0]
    e_table = float(np.sqrt(table[r][0]))
    if f"{e_scan:.2f}" == f"{e_table:.2f}":
        return f"here n = {n}, r = {r}: a validation RMSE of {e_scan:.2f} in both"
    return f"here n = {n}, r = {r}: {e_scan:.2f} against {e_table:.2f}, which that seeding rules out"
