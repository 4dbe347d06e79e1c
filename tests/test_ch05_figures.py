"""Chapter 5 page helpers: Fig. B5.4 (ICM against DCM: the drawn lines are the studies' variances, one panel per
example) and the evidence of (5.5d) (the regression noise's covariance, a batch-means error)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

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


def test_element_names_count_from_one_in_the_legend_tables_and_text():
    # the package names elements from zero ("Q[0,1]"); the page, like the thesis, from one
    st = CorrelationStudy(names=["Q[0,0]", "Q[0,1]", "R[0,0]"], truth=np.zeros(3), sizes=(100, 400),
                          estimates=_study(2, 3).estimates)
    fig = ch05.correlation_variance_figure({"one": st})
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["$Q_{11}$", "$Q_{12}$", "$R_{11}$"]
    assert ch05.one_based("rank 3; not determined: Q[0,0], Q[1, 2]; x[3]") == "rank 3; not determined: Q_11, Q_23; x[3]"
    assert ch05.one_based("Q[2,2]", math=True) == "$Q_{33}$" and ch05.one_based("R") == "R"


# -- the evidence of (5.5d): the regression noise's variance, with a batch-means error (issue 24 coverage) ---------------

def test_regression_noise_covariance_matches_a_simulation_of_its_definition():
    from booktools.chapters.ch05 import regression_noise_covariance

    # eta_k = e_(k+1) - A e_k + w_k simulated directly, two states with a non-symmetric A
    rng = np.random.default_rng(3)
    A = np.array([[0.7, 0.2], [-0.1, 0.5]])
    Q, S = np.array([[0.3, 0.1], [0.1, 0.2]]), np.array([[0.5, -0.2], [-0.2, 0.4]])
    n = 400_000
    e = rng.multivariate_normal(np.zeros(2), S, size=n + 1)
    w = rng.multivariate_normal(np.zeros(2), Q, size=n)
    eta = e[1:] - e[:-1] @ A.T + w
    sample = eta.T @ eta / n
    assert np.allclose(sample, regression_noise_covariance(A, Q, S), atol=0.01)
    with pytest.raises(ValueError, match="square of one size"):
        regression_noise_covariance(A, Q[:1], S)


def test_batch_means_error_against_the_long_run_variance_of_an_ar1_series():
    from booktools.chapters.ch05 import mean_with_batch_error

    # AR(1) x_k = phi x_(k-1) + u_k, var(u) = 1: the standard error of the mean of N samples is
    # sqrt(1 / (1 - phi)^2 / N) (the long-run variance), not sqrt(var(x) / N)
    phi, n = 0.6, 200_000
    rng = np.random.default_rng(5)
    u = rng.normal(size=n)
    x = np.empty(n)
    x[0] = u[0] / np.sqrt(1 - phi**2)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + u[k]
    d = mean_with_batch_error(x, n_batches=100)
    assert d["n"] == n and abs(d["mean"]) < 4 * d["se"]
    truth = np.sqrt(1 / (1 - phi) ** 2 / n)
    assert abs(d["se"] / truth - 1) < 0.35                       # 100 batches: about 7 % relative error
    assert d["se"] > 1.5 * x.std() / np.sqrt(n)                  # the naive error is too small by ~2
    with pytest.raises(ValueError, match="at least two per batch"):
        mean_with_batch_error(np.ones(10), n_batches=10)


def test_output_noise_covariance_matches_a_simulation_of_its_definition():
    from booktools.chapters.ch05 import output_noise_covariance

    # kappa_k = v_k - C e_k simulated directly: two outputs, three states
    rng = np.random.default_rng(4)
    C = np.array([[1.0, 0.5, 0.0], [0.0, 2.0, -1.0]])
    R, S = np.array([[0.3, 0.05], [0.05, 0.2]]), np.diag([0.5, 0.2, 0.4])
    n = 400_000
    kappa = rng.multivariate_normal(np.zeros(2), R, size=n) - rng.multivariate_normal(np.zeros(3), S, size=n) @ C.T
    assert np.allclose(kappa.T @ kappa / n, output_noise_covariance(C, R, S), atol=0.01)
    with pytest.raises(ValueError, match="need C"):
        output_noise_covariance(C, R[:1, :1], S)
