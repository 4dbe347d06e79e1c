"""Chapter 6's figure: the OE and ARX estimates of the univariate direct filter against N (Fig. B6.1), the
full parameter (6.27) of a direct filter (:func:`full_parameter`) and its free parameter as a table with labelled
blocks (:func:`theta_table`).

``fits`` is ``{N: {"A1_OE": (n_mc,), "By0_OE": (n_mc,), "A1_ARX": ..., "By0_ARX": ..., ...}}``:
the two parameters ``A^[1]`` and ``B_y^[0]`` of each structure, replica by replica
(:func:`ddfilter_lite.comparison.paired.columns` of :func:`ddfilter_lite.direct.replicas.oe_arx_replica`).
The residual figures use :func:`booktools.plots.plot_residual_analysis`.
"""

from __future__ import annotations

import numpy as np

from booktools import plots

__all__ = ["PARAMETERS", "PARAMETER_LABELS", "estimates_figure", "full_parameter", "theta_table"]

#: The univariate direct filter's parameters, by name: ``theta = [A^[1], B_y^[0]]`` (7.11).
PARAMETERS = {"A1": "A^[1]", "By0": "B_y^[0]"}
#: The same parameters as a figure shows them (matplotlib's mathtext).
PARAMETER_LABELS = {"A1": r"$A^{[1]}$", "By0": r"$B_y^{[0]}$"}


def estimates_figure(fits, theta0):
    """Fig. B6.1: mean +- 1 sd of the OE and ARX estimates of ``A^[1]`` and ``B_y^[0]``; ``theta0`` by parameter name."""
    fig, axes = plots.new_figure(1, 2, width=3.4, height=3.0)
    for ax, (par, label) in zip(axes[0], PARAMETER_LABELS.items()):
        for structure, color, shift in (("OE", plots.SOLUTION_COLORS["Direct"], 0.96),
                                        ("ARX", plots.COLORS["prediction"], 1.04)):
            plots.errorbars_by_size(ax, {n: f[f"{par}_{structure}"] for n, f in fits.items()}, k=1, spread="sd",
                                    shift=shift, color=color, label=rf"{structure} (mean $\pm$ 1 sd)")
        ax.axhline(theta0[par], color="black", lw=1, label=r"Kalman filter's $\theta_0$")
        ax.set_title(f"direct estimates of {label}", fontsize=9)
        ax.set_ylabel(f"estimate of {label}")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def full_parameter(flt):
    """The full parameter (6.27) of a direct filter, :math:`[A^{[0]}, A^{[1]}, B_y^{[0]}, B_u^{[0]}, B_u^{[1]}]`,
    with the fixed blocks :math:`A^{[0]} = I` and :math:`B_u^{[0]} = 0` of (6.22) put back beside the free ones of
    the filter's ``A1``, ``By0``, ``Bu1``: an array of shape ``(n_x, 2 n_x + n_y + 2 n_u)``.

    Examples
    --------
    >>> from ddfilter_lite.foundations.kalman import SteadyStateFilter
    >>> full_parameter(SteadyStateFilter(A1=[[0.5]], By0=[[0.5]])).tolist()
    [[1.0, 0.5, 0.5]]
    """
    A1, By0, Bu1 = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (flt.A1, flt.By0, flt.Bu1))
    nx = A1.shape[0]
    Bu1 = Bu1.reshape(nx, -1) if Bu1.size else np.zeros((nx, 0))
    return np.hstack([np.eye(nx), A1, By0, np.zeros_like(Bu1), Bu1])


def theta_table(flt, digits=4):
    """The free parameter :math:`\\theta = [A^{[1]}, B_y^{[0]}, B_u^{[1]}]` (6.39a) of a direct filter as a table:
    ``(rows, headers)`` for :func:`booktools.report.markdown_table`, one row per filtered state, each column
    headed by its block and, in a block of several columns, its column number.

    Examples
    --------
    >>> from ddfilter_lite.foundations.kalman import SteadyStateFilter
    >>> rows, headers = theta_table(SteadyStateFilter(A1=[[0.5]], By0=[[0.25]]))
    >>> headers, rows
    (['state', 'A^[1]', 'B_y^[0]'], [('1', '0.5000', '0.2500')])
    """
    blocks = {"A^[1]": flt.A1, "B_y^[0]": flt.By0, "B_u^[1]": flt.Bu1}
    nx = np.atleast_2d(np.asarray(flt.A1, dtype=float)).shape[0]
    columns, headers = [], ["state"]
    for name, block in blocks.items():
        block = np.asarray(block, dtype=float).reshape(nx, -1) if np.size(block) else np.zeros((nx, 0))
        for j in range(block.shape[1]):
            headers.append(name if block.shape[1] == 1 else f"{name} col {j + 1}")
            columns.append(block[:, j])
    rows = [(str(i + 1), *(f"{c[i]:.{digits}f}" for c in columns)) for i in range(nx)]
    return rows, headers
