"""Every figure function of the book passes the figure lint (booktools.figures.lint_figure).

The chapters' figure functions are drawn here from small synthetic inputs of the shapes the
notebooks pass (the heavy chapters are not executed for this), and each figure is linted as
show_figure lints it: axis labels, legend entries with a visible mark drawn in view, maths as
mathtext, text at least 9 px on screen at the column's width. The registry's kind decides
whether a figure is a diagram. A new figure function must be added to FIGURES.
"""

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from booktools import figures, plots  # noqa: E402
from booktools.chapters import beyond, ch01, ch02, ch03, ch04, ch05, ch06, ch07  # noqa: E402
from ddfilter_lite import thesis_data  # noqa: E402
from ddfilter_lite.comparison.correlation_methods import CorrelationStudy  # noqa: E402
from ddfilter_lite.comparison.experiments import aerospace_experiment, array_name, univariate_experiment  # noqa: E402
from ddfilter_lite.comparison.montecarlo import ExperimentResults  # noqa: E402
from ddfilter_lite.comparison.open_questions import ESTIMATE_B_SOLUTIONS, stored_name  # noqa: E402
from ddfilter_lite.direct.residuals import residual_analysis, whiteness_test  # noqa: E402
from ddfilter_lite.foundations import gh, scales  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


CH05_SIZES = (100, 200, 500, 1000, 2000, 6000)   # the sizes of the notebooks' parameters: the tick labels' test


def _rng(k=0):
    return np.random.default_rng([29, k])


def _results(name, rng, n=25, nz=1, solutions=tuple(ch07.FOUR)):
    arrays = {array_name("fit", s): 80 + 5 * rng.normal(size=(n, nz)) for s in solutions}
    arrays.update({array_name("theta", s): rng.normal(size=(n, 2)) for s in solutions})
    failed = np.zeros((n, len(solutions)), bool)
    return ExperimentResults(name, solutions, arrays, failed, np.full(failed.shape, ""))


# -- the figures, one builder per registry number ------------------------------------------

def fig_1_1():
    fig, ax = plots.new_figure(width=10, height=6.5)   # as the notebook calls it
    ch01.draw_timeline(ax)
    return fig


def _two_scales(errors):
    return lambda: ch02.two_scales_figure([80.0, 90.0], errors)


def fig_b2_1():
    rng = _rng(1)
    means = {d: scales.running_mean(80 + 2 * rng.normal(size=500)) for d in ("uniform", "gaussian")}
    return ch02.running_mean_figure(means, 80.0, 2.0)


def fig_2_2():
    three = thesis_data.load("ch02_scales")["three_days"]
    days, z, e = np.array([1.0, 2.0, 3.0]), np.array(three["readings_kg"]), three["error_kg"]
    _, lines = scales.admissible_slope_range(days, z, e)
    paths = list(scales.sample_admissible_paths(z, e, 8, _rng(2)))
    a, b = scales.least_squares_line(days, z)
    return ch02.paths_figure(days, z, e, paths, lines, three["example_path_kg"], (a, b))


def _readings(label):
    def build():
        d = np.arange(1.0, 13.0)
        z = 80 + 0.5 * d + _rng(3).normal(size=12)
        return ch02.readings_figure(d, z, 2.0, np.full(12, z.mean()), label)
    return build


def fig_2_4():
    return ch02.step_figure(80.0, 84.0, 81.0, 82.2)


def _gh_run(title):
    def build():
        d = np.arange(1.0, 13.0)
        z = 80 + 0.45 * d + _rng(4).normal(size=12)
        result = SimpleNamespace(estimates=z - 0.2, predictions=z + 0.3)
        return ch02.gh_run_figure(d, z, 80.0, result, 80.0, 0.4536, 1.0, title)
    return build


def fig_b2_2():
    G, H = np.meshgrid(np.linspace(-0.2, 2.2, 61), np.linspace(-0.5, 4.5, 61))
    return ch02.stability_figure(G, H, gh.gh_spectral_radius(G, H),
                                 {"2.5a": (0.4, 0.0), "2.5b": (0.4, 0.0), "2.5c": (0.4, 1 / 3)})


def fig_b3_1():
    rng, n, nx = _rng(5), 30, 2
    x_mean = np.cumsum(rng.normal(size=(n, nx)), axis=0)
    P = np.stack([np.diag(1 + 0.1 * k * np.ones(nx)) for k in range(n)])
    return ch03.moments_figure({"x_mean": x_mean, "P": P}, x_mean + 0.1, P * 1.05)


def fig_3_2():
    grid = np.linspace(-8, 8, 401)
    pdf = lambda m, s: np.exp(-0.5 * ((grid - m) / s) ** 2) / (s * np.sqrt(2 * np.pi))
    dens = SimpleNamespace(prior=[pdf(0, 2), pdf(0.5, 1.5), pdf(1, 1.2)], likelihood=[pdf(1, 1)] * 3,
                           posterior=[pdf(0.5, 0.9), pdf(0.8, 0.8), pdf(1, 0.7)])
    return ch03.posterior_figure(grid, dens, [0.3, 0.9, 1.1], [1.0, 1.2, 0.8])


def fig_b3_2():
    k = np.arange(60)
    return ch03.convergence_figure(np.exp(-0.3 * k) + 1e-16, 0.5 * np.exp(-0.3 * k) + 1e-16)


def fig_b3_3():
    rng = _rng(6)
    e = rng.normal(size=(500, 2))
    tests = {"optimal filter": whiteness_test(e, max_lag=30),
             "Q believed 100x too small": whiteness_test(np.cumsum(e, axis=0) * 0.1 + e, max_lag=30)}
    return ch03.whiteness_figure(tests)


def fig_4_4():
    t = np.linspace(0, 30, 3000)
    return ch04.attractor_figure(np.column_stack([np.sin(t), np.cos(t), t]))


def fig_4_5():
    k = np.arange(2000, 3000)
    z = np.sin(k / 20)
    return ch04.validation_figure(k, z, z + 0.1, "direct filter, r = 6, n = 3")


def fig_b4_1():
    table = {r: (1.0 / r + 0.5, None) for r in range(1, 9)}
    return ch04.selection_figure(table, 0.8, _rng(7).normal(size=1000))


def fig_b5_1():
    rng = _rng(8)
    ident = {n: {k: rng.normal(size=12) for k in ("A_LS", "A_IV", "C_LS", "C_IV")} for n in CH05_SIZES}
    return ch05.identification_figure(ident, {"A": 0.8, "C": 3.0}, {"A": 0.7, "C": 2.5})


def fig_b5_2():
    rng = _rng(9)
    runs = {n: {f"{q}_{v}": rng.normal(size=12) for q in "QR" for v in ("true_ls", "iv_ls", "constrained")}
            for n in CH05_SIZES}
    return ch05.als_figure(runs, {"Q": 0.01, "R": 0.1})


def fig_b5_3():
    rng = _rng(10)
    q, r = 0.1 + 0.1 * rng.normal(size=50), 0.1 + 0.1 * rng.normal(size=50)
    e = {"Q_iv_ls": q, "R_iv_ls": r, "Q_constrained": np.maximum(q, 0), "R_constrained": np.maximum(r, 0)}
    return ch05.constraint_figure(e, {"Q": 0.1, "R": 0.1}, "ALS estimates, N = 200, 50 replicas")


def fig_b5_4():
    def study(seed, p):
        rng = np.random.default_rng(seed)
        sizes = (100, 400, 1600)
        est = {m: {n: rng.normal(size=(20, p)) / np.sqrt(n) for n in sizes} for m in ("ICM", "DCM (ALS, 5.42)")}
        names = [f"Q[{j},{j}]" for j in range(p - 1)] + ["R[0,0]"]
        return CorrelationStudy(names=names, truth=np.zeros(p), sizes=sizes, estimates=est)
    return ch05.correlation_variance_figure({f"example {i}": study(i, 2 + i % 3) for i in range(4)})


def fig_b6_1():
    rng = _rng(11)
    fits = {n: {f"{p}_{s}": rng.normal(size=10) for p in ch06.PARAMETERS for s in ("OE", "ARX")} for n in (200, 1000, 6000)}
    return ch06.estimates_figure(fits, {"A1": 0.5, "By0": 0.3})


def _residuals(ne, nu, **names):
    def build():
        rng = _rng(12)
        ra = residual_analysis(rng.normal(size=(800, ne)), rng.normal(size=(800, nu)), max_lag=20)
        return plots.plot_residual_analysis(ra, **names)[0]
    return build


def _univariate():
    rng = _rng(13)
    specs = {n: univariate_experiment(n) for n in ("E1", "E2", "E3", "E4", "E5", "E6")}
    results = {}
    for n in specs:
        r = _results(n, rng)
        r.arrays.update({k: rng.normal(size=(25, 1, 1)) for k in "ACQR"})
        results[n] = r
    return results, specs


def _multivariate():
    rng = _rng(14)
    truth = aerospace_experiment().model
    res = _results("mv", rng, nz=3)
    res.arrays.update({k: getattr(truth, k) + 0.01 * rng.normal(size=(25, *getattr(truth, k).shape)) for k in "ACQR"})
    return res, truth


def _sweep(nz):
    rng = _rng(15)
    sizes = (50, 100, 200, 500, 1000, 2000, 6000) if nz == 1 else (100, 200, 400, 800)   # ch07_sweep's
    return {n: _results(f"N{n}", rng, nz=nz) for n in sizes}


def _beyond_res(n=30):
    rng = _rng(16)
    res = {stored_name("fit", s): 80 + 5 * rng.normal(size=(n, 3)) for s in ESTIMATE_B_SOLUTIONS}
    res.update({stored_name("failed", s): np.zeros(n) for s in ESTIMATE_B_SOLUTIONS})
    return res


def fig_b8_3():
    rng = _rng(17)
    results = {e: {stored_name("theta_error", k): np.abs(rng.normal(size=20)) * 0.1 for k in ("filtered", "predicted")}
               for e in ("E1", "E5", "multivariate")}
    return beyond.predicted_figure(results)


def fig_b8_4():
    rng = _rng(18)
    orders, sizes = (1, 2, 3), (200, 6000)
    results = {}
    for name in ("x1", "x2", "x3", "x1 - x2 + x3"):
        for n in sizes:
            res = {stored_name("fit", "baseline"): 80 + rng.normal(size=20)}
            res.update({stored_name("fit", "direct", k): 78 + rng.normal(size=20) for k in orders})
            results[(name, n)] = res
    return beyond.partial_figure(results, orders, sizes)


UNI = ("E5", "E6")
FIGURES = {
    "1.1": fig_1_1,
    "2.1a": _two_scales([8.0, 8.0]), "2.1b": _two_scales([3.0, 9.0]), "2.1c": _two_scales([1.0, 9.0]),
    "B2.1": fig_b2_1, "2.2": fig_2_2,
    "2.3a": _readings("constant weight: mean 82.10 kg"), "2.3b": _readings("least squares: 0.52 kg/day"),
    "2.4": fig_2_4,
    "2.5a": _gh_run("Algorithm 2.1, gain rate +1 kg/day"), "2.5b": _gh_run("Algorithm 2.1, gain rate -1 kg/day"),
    "2.5c": _gh_run("Algorithm 2.2, initial rate -1 kg/day, h = 1/3"),
    "B2.2": fig_b2_2,
    "B3.1": fig_b3_1, "3.1": ch03.network_figure, "3.2": fig_3_2, "3.3": ch03.recursion_figure,
    "B3.2": fig_b3_2, "B3.3": fig_b3_3,
    "4.1": ch04.paradigms_figure, "4.2": ch04.feedback_figure, "4.3": ch04.feedback_free_figure,
    "4.4": fig_4_4, "4.5": fig_4_5, "B4.1": fig_b4_1,
    "B5.1": fig_b5_1, "B5.2": fig_b5_2, "B5.3": fig_b5_3, "B5.4": fig_b5_4,
    "B6.1": fig_b6_1,
    "B6.2": _residuals(1, 1, residual_names=["residual"], input_names=["y"], title="OE structure, N = 6000"),
    "B6.3": _residuals(1, 1, residual_names=["residual"], input_names=["y"], title="ARX structure, N = 6000"),
    "7.1": lambda: ch07.matrix_figure(*_univariate(), list(UNI)),
    "7.2": lambda: ch07.matrix_figure(*_univariate(), list(_univariate()[0])),
    "7.3": lambda: ch07.theta_figure(*_univariate(), list(UNI)),
    "7.4": lambda: ch07.theta_figure(*_univariate(), list(_univariate()[0])),
    "7.5": _residuals(1, 1, residual_names=["residual"], input_names=["y"], title="OE direct filter, experiment E6"),
    "7.6": _residuals(1, 1, residual_names=["residual"], input_names=["y"], title="ARX direct filter, experiment E6"),
    "7.7": lambda: ch07.fit_figure(_univariate()[0], list(UNI)),
    "7.8": lambda: ch07.fit_figure(_univariate()[0], list(_univariate()[0])),
    "7.9": lambda: ch07.norms_figure(*_multivariate()),
    "7.10": lambda: ch07.element_figure(*_multivariate(), "A"),
    "7.11": lambda: ch07.element_figure(*_multivariate(), "C"),
    "7.12": lambda: ch07.element_figure(*_multivariate(), "Q"),
    "7.13": lambda: ch07.element_figure(*_multivariate(), "R"),
    "7.14": lambda: ch07.state_fit_figure(_multivariate()[0]),
    "B7.1": lambda: ch07.input_figure(aerospace_experiment()),
    "B7.2": _residuals(3, 2, residual_names=["e1", "e2", "e3"], input_names=["y", "u"],
                       title="OE direct filter, multivariate example"),
    "B7.3": lambda: ch07.sweep_figure(_sweep(1), lambda f: f[:, 0], "univariate example (7.2), SNR 3"),
    "B7.4": lambda: ch07.sweep_figure(_sweep(3), lambda f: np.mean(f, axis=1),
                                      "multivariate example (7.21), fit averaged over the states", ylim=(-50, 100)),
    "B8.1": lambda: beyond.estimate_b_figure(_beyond_res(), list(ESTIMATE_B_SOLUTIONS)),
    "B8.2": lambda: beyond.sweep_figure({n: _beyond_res() for n in (200, 400, 800)}, list(ESTIMATE_B_SOLUTIONS)),
    "B8.3": fig_b8_3,
    "B8.4": fig_b8_4,
}


def test_every_registered_figure_has_a_builder_here():
    assert set(FIGURES) == set(figures.figure_registry())


@pytest.mark.parametrize("number", sorted(FIGURES))
def test_the_figure_passes_the_lint(number, tmp_path, monkeypatch):
    info = figures.figure_registry()[number]
    fig = FIGURES[number]()
    assert figures.lint_figure(fig, diagram=info.diagram) == []
    monkeypatch.setenv(figures.ENV_FIGURE_DIR, str(tmp_path))
    figures.show_figure(fig, number)   # saved as the build saves it, and its resolution checked
    assert figures.png_width(tmp_path / info.file) >= figures.RESOLUTION * figures.WIDEST_PX


def test_size_labels_thin_out_on_a_narrow_axis_only():
    sizes = [100, 200, 400, 800]
    wide = plots.new_figure(width=6.4)[1]
    narrow = plots.new_figure(width=1.6)[1]
    assert plots.size_labels(sizes, wide) == ["100", "200", "400", "800"]
    assert plots.size_labels(sizes, narrow) == ["100", "", "400", ""]
    assert plots.size_labels([100, 200, 500, 1000, 2000, 6000]) == ["100", "", "500", "", "2000", "6000"]
