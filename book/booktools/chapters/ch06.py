"""Chapter 6's figure: the OE and ARX estimates of the univariate direct filter against N (Fig. B6.1).

``fits`` is ``{N: {"OE": (n_mc, 2), "ARX": (n_mc, 2), ...}}``: the two parameters
``[A^[1], B_y^[0]]`` of each replica (:func:`ddfilter_lite.comparison.paired.columns` of the
replicas of one sample size). The residual figures use :func:`booktools.plots.plot_residual_analysis`.
"""

from __future__ import annotations

from booktools import plots

__all__ = ["estimates_figure"]


def estimates_figure(fits, theta0):
    """Fig. B6.1: mean +- 1 sd of the OE and ARX estimates of ``A^[1]`` and ``B_y^[0]``, with ``theta0``."""
    fig, axes = plots.new_figure(1, 2, width=4.6, height=3.3)
    for j, (ax, name) in enumerate(zip(axes[0], ("A^[1]", "B_y^[0]"))):
        for structure, color, shift in (("OE", plots.SOLUTION_COLORS["Direct"], 0.96),
                                        ("ARX", plots.COLORS["prediction"], 1.04)):
            plots.errorbars_by_size(ax, {n: f[structure][:, j] for n, f in fits.items()}, k=1, spread="sd",
                                    shift=shift, color=color, label=f"{structure} (mean +- 1 sd)")
        ax.axhline(theta0[j], color="black", lw=1, label="theta_0")
        ax.set_title(f"direct estimates of {name}", fontsize=10)
    axes[0, 0].legend(fontsize=7)
    return fig
