"""The standard solution (Chapter 5) ends in the reference equation (6.18), and Monte-Carlo accounting."""

import numpy as np
import pytest

from ddfilter_lite import thesis_data
from ddfilter_lite.comparison.montecarlo import replica_rngs, run_replicas
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, desired_variable, simulate, stationary_initial
from ddfilter_lite.standard.identification import IdentificationData
from ddfilter_lite.standard.solution import standard_solution

E3 = thesis_data.load("ch07_univariate")["experiments"]["E3"]
UNI = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[E3["Q"]]], [[E3["R"]]]))


def dataset(rng, n):
    tr = simulate(UNI, n, rng)
    return IdentificationData(tr.y, desired_variable(tr.x, [[E3["Sigma_e"]]], rng))


def test_standard_filters_converge_to_the_baseline_theta():
    theta0 = steady_state_kalman(UNI).filter.theta
    d = dataset(np.random.default_rng(3), 200_000)
    qr = standard_solution(d, Q=[[E3["Q"]]], R=[[E3["R"]]])
    qhat = standard_solution(d)
    assert qr.name == "Standard QR" and qhat.name == "Standard QhatRhat" and qhat.als is not None
    np.testing.assert_allclose(qr.filter.theta, theta0, atol=0.01)
    np.testing.assert_allclose(qhat.filter.theta, theta0, atol=0.02)


def test_standard_solution_with_input_and_known_B(rng):
    aero = thesis_data.load("ch07_aerospace")
    plant = LinearStateSpace(aero["A"], aero["C"], aero["Q"], aero["R"], B=aero["B"],
                             x0_mean=np.zeros(3), P0=np.eye(3) * 0.01)
    n = 3000
    u = 0.1 * np.sin(2 * np.pi * np.arange(n)[:, None] * 7 / n)
    tr = simulate(plant, n, rng, u=u)
    d = IdentificationData(tr.y, desired_variable(tr.x, aero["Sigma_e"], rng), u)
    sol = standard_solution(d, Q=aero["Q"], R=aero["R"], B=aero["B"])
    assert sol.filter.theta.shape == (3, 3 + 1 + 1)
    assert sol.filter.is_stable()


def test_standard_solution_argument_errors(rng):
    d = dataset(rng, 300)
    with pytest.raises(ValueError, match="give both Q and R"):
        standard_solution(d, Q=[[0.1]])
    with pytest.raises(TypeError, match="IdentificationData"):
        standard_solution((d.y, d.z))


def test_replicas_are_independent_of_how_many_run():
    a = [r.normal() for r in replica_rngs(7, 5)]
    b = [r.normal() for r in replica_rngs(7, 50)][:5]
    assert a == b


def test_failed_replicas_are_counted_not_dropped():
    def fn(rng, i):
        if i % 4 == 1:
            raise ValueError(f"bad replica {i}")
        return i

    run = run_replicas(fn, 10, seed=0, progress=False)
    assert run.n_failed == 3 and [i for i, _ in run.failures] == [1, 5, 9]
    assert run.results[1] is None and run.ok == [0, 2, 3, 4, 6, 7, 8]
    assert "3 failed (ValueError: 3)" in run.summary()


def test_replicas_do_not_depend_on_the_number_of_workers(capsys):
    offset = 3.0  # a closure, as a notebook cell writes one

    def fn(rng, i):
        if i % 7 == 3:
            raise ValueError(f"bad replica {i}")
        return float(rng.normal() + offset), i

    one = run_replicas(fn, 23, seed=[4, 2], progress=False)
    two = run_replicas(fn, 23, seed=[4, 2], n_workers=2, label="two")
    assert two.results == one.results and two.failures == one.failures == [(3, "ValueError: bad replica 3"),
                                                                            (10, "ValueError: bad replica 10"),
                                                                            (17, "ValueError: bad replica 17")]
    assert one.results[0][0] == replica_rngs([4, 2], 1)[0].normal() + offset
    assert "two: 23/23 done, 3 failed" in capsys.readouterr().out
    with pytest.raises(ValueError, match="n_workers must be at least 1"):
        run_replicas(fn, 3, seed=0, n_workers=0)


def test_standard_solution_reuses_a_given_system_bit_for_bit():
    """``system=(A, B, C)`` of an earlier solution of the same data gives the same filter as identifying again."""
    from ddfilter_lite.comparison.experiments import aerospace_experiment

    spec = aerospace_experiment()
    data, _ = spec.identification(np.random.default_rng(5))
    first = standard_solution(data, Q=spec.model.Q, R=spec.model.R, estimate_B=True)
    again = standard_solution(data, estimate_B=True)
    reused = standard_solution(data, estimate_B=True, system=(first.A, first.B, first.C))
    for name in ("A", "B", "C", "Q", "R"):
        assert np.array_equal(getattr(again, name), getattr(reused, name)), name
    assert np.array_equal(again.filter.theta, reused.filter.theta)
    with pytest.raises(ValueError, match="system must be"):
        standard_solution(data, estimate_B=True, system=(first.A, first.B[:, :0], first.C))
