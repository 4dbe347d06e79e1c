"""Fig. B5.4 (ICM against DCM): the drawn lines are the studies' variances, one panel per example."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from booktools.chapters import ch05  # noqa: E402
from ddfilter_lite.comparison.correlation_methods import CorrelationStudy  # noqa: E402


def _study(seed, p):
    rng = np.random.default_rng(seed)
    sizes = (100, 400)
    est = {m: {n: rng.normal(size=(20, p)) / np.sqrt(n) for n in sizes} for m in ("ICM", "DCM (ALS, 5.42)")}
    return CorrelationStudy(names=[f"e{j}" for j in range(p)], truth=np.zeros(p), sizes=sizes, estimates=est)


def test_correlation_variance_figure_draws_each_methods_variance_per_element():
    studies = {"one": _study(0, 2), "two": _study(1, 3)}
    fig = ch05.correlation_variance_figure(studies)
    axes = fig.axes
    assert len(axes) == 2
    for ax, st in zip(axes, studies.values()):
        lines = ax.get_lines()
        assert len(lines) == 2 * len(st.names)
        for j in range(len(st.names)):
            for k, meth in enumerate(("ICM", "DCM (ALS, 5.42)")):
                line = lines[2 * j + k]
                np.testing.assert_allclose(line.get_xdata(), st.sizes)
                np.testing.assert_allclose(line.get_ydata(), [st.variance(meth, n)[j] for n in st.sizes])
