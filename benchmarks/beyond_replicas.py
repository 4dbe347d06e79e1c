"""Benchmark: the replicas of the *Beyond* pages and the Lorenz network's training step, against naive versions.

Run with ``.venv/bin/python benchmarks/beyond_replicas.py``. Three cases, each timed in the same
run against the data-simulation floor (drawing the replica's data alone) and against a naive
version that repeats work the package does once:

* ``estimate_b_replica`` (aerospace experiment, N_ID = 200): the naive replica computes each
  solution on its own (the IV identification of A, B and C for each of the two B-estimated
  standard solutions, the Baseline's DARE in every replica);
* ``partial_state_replica`` (z = x1 - x2 + x3, N_ID = 200 and 6000): no naive version (it does
  no repeated work); its time against the floor;
* one Levenberg-Marquardt fit of the Lorenz network (r = 12, n = 5 lags, the notebook's data,
  no early stopping, 150 evaluations): the naive residual function computes the tanh layer
  again for the Jacobian at the point it has just evaluated, and again inside the Jacobian;
  the package computes it once per point. Both must reach the same bits.

Prints times per replica or fit and the ratios, and whether the naive and package results
are identical. Interleaved (naive, package, naive, ...) so that load on the machine falls on
both alike. Not a test.
"""

import time

import numpy as np

from ddfilter_lite import thesis_data
from ddfilter_lite.comparison.experiments import aerospace_experiment
from ddfilter_lite.comparison.metrics import filter_fit
from ddfilter_lite.comparison.open_questions import (
    ESTIMATE_B_SOLUTIONS,
    estimate_b_replica,
    partial_state_replica,
    stored_name,
)
from ddfilter_lite.direct.levenberg import levenberg_marquardt
from ddfilter_lite.direct.lorenz import Network, lag_matrix, simulate_lorenz
from ddfilter_lite.direct.oe import fit_oe
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.standard.solution import standard_solution
from ddfilter_lite.standard.subspace import subspace_filter


def naive_estimate_b(experiment, rng):
    """The six solutions of estimate_b_replica, each computed from scratch."""
    model = experiment.model
    data, tr = experiment.identification(rng)
    makers = (lambda: steady_state_kalman(model).filter,
              lambda: standard_solution(data, Q=model.Q, R=model.R, B=model.B).filter,
              lambda: standard_solution(data, Q=model.Q, R=model.R, estimate_B=True).filter,
              lambda: standard_solution(data, estimate_B=True).filter,
              lambda: subspace_filter(data).filter,
              lambda: fit_oe(data).filter)
    out = {}
    for name, make in zip(ESTIMATE_B_SOLUTIONS, makers, strict=True):
        try:
            out[stored_name("fit", name)] = filter_fit(make().require_stable(), tr.y, tr.x, experiment.n_id, tr.u)
        except Exception:
            out[stored_name("fit", name)] = np.full(model.nx, np.nan)
    return out


def interleaved(funcs, seeds):
    """Seconds per call of each function over ``seeds`` (alternating order), and the results of the last two."""
    total = dict.fromkeys(funcs, 0.0)
    results = {name: [] for name in funcs}
    for i, ss in enumerate(seeds):
        for name in (list(funcs) if i % 2 == 0 else list(funcs)[::-1]):
            start = time.perf_counter()
            results[name].append(funcs[name](np.random.default_rng(ss)))
            total[name] += time.perf_counter() - start
    return {name: t / len(seeds) for name, t in total.items()}, results


def same_fits(a, b):
    return all(np.array_equal(x[k], y[k], equal_nan=True) for x, y in zip(a, b, strict=True) for k in x)


def estimate_b_case(n):
    spec = aerospace_experiment()
    seeds = np.random.SeedSequence([2023, 1]).spawn(n + 1)
    estimate_b_replica(spec, np.random.default_rng(seeds[0]))   # compile and warm up
    naive_estimate_b(spec, np.random.default_rng(seeds[0]))
    t, res = interleaved({"floor": lambda rng: spec.identification(rng), "naive": lambda rng: naive_estimate_b(spec, rng),
                          "package": lambda rng: estimate_b_replica(spec, rng)}, seeds[1:])
    print(f"estimate_b_replica (N_ID = {spec.n_id}, {n} replicas): package {1e3 * t['package']:.1f} ms, naive "
          f"{1e3 * t['naive']:.1f} ms (ratio {t['naive'] / t['package']:.2f}x), data simulation {1e3 * t['floor']:.1f} ms "
          f"(package / floor {t['package'] / t['floor']:.0f}x); the same fits: {same_fits(res['naive'], res['package'])}")


def partial_state_case(n_id, n):
    spec = aerospace_experiment(n_id=n_id)
    c2 = [1.0, -1.0, 1.0]
    seeds = np.random.SeedSequence([2025, 3, n_id]).spawn(n + 1)
    partial_state_replica(spec, c2, np.random.default_rng(seeds[0]))
    t, _ = interleaved({"floor": lambda rng: spec.identification(rng),
                        "package": lambda rng: partial_state_replica(spec, c2, rng)}, seeds[1:])
    print(f"partial_state_replica (N_ID = {n_id}, {n} replicas): package {1e3 * t['package']:.1f} ms, data simulation "
          f"{1e3 * t['floor']:.1f} ms (package / floor {t['package'] / t['floor']:.0f}x)")


def lorenz_case(r=12, n_lags=5, max_nfev=150, repeat=3):
    spec = thesis_data.load("ch04_lorenz")
    data = simulate_lorenz(spec["N"], np.random.default_rng(2022), x0=spec["initial_state"], burn_in=spec["burn_in"],
                           sd_v=spec["sd_v"], sd_e=spec["sd_e"], **spec["parameters"])
    X, z = lag_matrix(data.y, n_lags)[: spec["N_ID"]], data.z[n_lags - 1:][: spec["N_ID"]]
    net = Network(np.zeros(Network.n_params(r, n_lags)), r, n_lags, X.mean(0), X.std(0), z.mean(), z.std())
    Xs, target = net.standardized(X), (z - net.mu_out) / net.sd_out

    def naive(q, jac):   # the layer again for the residual at an accepted point, and again in the Jacobian
        res = net.raw_output(Xs, q) - target
        return (res, net.jacobian(Xs, q)) if jac else res

    def package():
        last = {}

        def fun(q, jac):   # as fit_network: the layer once per point
            if last.get("key") != q.tobytes():
                h = net.hidden(Xs, q)
                last.update(key=q.tobytes(), h=h, res=net.raw_output(Xs, q, h=h) - target)
            return (last["res"], net.jacobian(Xs, q, h=last["h"])) if jac else last["res"]
        return fun

    x0 = np.random.default_rng(1).normal(0, 0.5, Network.n_params(r, n_lags))
    floor = time.perf_counter()
    for _ in range(repeat):
        simulate_lorenz(spec["N"], np.random.default_rng(2022), x0=spec["initial_state"], burn_in=spec["burn_in"],
                        sd_v=spec["sd_v"], sd_e=spec["sd_e"], **spec["parameters"])
    floor = (time.perf_counter() - floor) / repeat
    t = {"naive": 0.0, "package": 0.0}
    sols = {}
    for i in range(repeat):
        for name in (("naive", "package") if i % 2 == 0 else ("package", "naive")):
            fun = naive if name == "naive" else package()
            start = time.perf_counter()
            sols[name] = levenberg_marquardt(fun, x0, max_nfev=max_nfev, normal_equations=True)
            t[name] += (time.perf_counter() - start) / repeat
    same = np.array_equal(sols["naive"].x, sols["package"].x) and sols["naive"].nfev == sols["package"].nfev
    print(f"Lorenz network r = {r}, n = {n_lags} ({sols['package'].nfev} evaluations, {sols['package'].njev} Jacobians): "
          f"package {t['package']:.2f} s, naive {t['naive']:.2f} s (ratio {t['naive'] / t['package']:.2f}x), data "
          f"simulation {floor:.2f} s (package / floor {t['package'] / floor:.0f}x); the same bits: {same}")


def main():
    estimate_b_case(40)
    partial_state_case(200, 20)
    partial_state_case(6000, 4)
    lorenz_case()


if __name__ == "__main__":
    main()
