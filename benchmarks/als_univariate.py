"""Benchmark: one univariate ALS call (m = 15, N = 6000), against a naive implementation.

Run with ``.venv/bin/python benchmarks/als_univariate.py``. Prints the time per call of

* the package's NNLS path (the one the univariate Chapter 7 experiments use),
* the package's SDP path (a fresh cvxpy problem per call, solver cold-started: no state kept),
* a naive baseline measured in the same run: Python-loop predictor, and a fresh cvxpy
  problem built and solved for every call,

and the ratios. Not a test: timings depend on the machine.
"""

import time

import cvxpy as cp
import numpy as np

from ddfilter_lite.foundations.models import LinearStateSpace, simulate, stationary_initial
from ddfilter_lite.standard.covariance import als_design, autocovariance_least_squares, default_predictor_gain

A, C, Q, R = 0.8, 3.0, 0.1, 0.158
N, M = 6000, 15


def naive_als(y, L):
    x, eps = 0.0, np.empty(len(y))
    for k, yk in enumerate(y):  # predictor (5.28), one step at a time
        eps[k] = yk - C * x
        x = A * (x + L * eps[k])
    eps = eps[6:]
    b = np.array([eps[t:] @ eps[: len(eps) - t] / (len(eps) - t) for t in range(M)])
    design = als_design([[A]], [[C]], [[L]], M)
    q, r = cp.Variable(nonneg=True), cp.Variable(nonneg=True)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(design @ cp.hstack([q, r]) - b)))
    prob.solve(solver=cp.CLARABEL)
    return q.value, r.value


def timed(fn, repeat):
    fn()  # warm-up (imports, first compilation)
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def main():
    rng = np.random.default_rng(0)
    y = simulate(stationary_initial(LinearStateSpace([[A]], [[C]], [[Q]], [[R]])), N, rng).y
    L = default_predictor_gain([[A]], [[C]])[0, 0]
    t_nnls = timed(lambda: autocovariance_least_squares([[A]], [[C]], y, m=M), 200)
    t_sdp = timed(lambda: autocovariance_least_squares([[A]], [[C]], y, m=M, method="sdp"), 50)
    t_naive = timed(lambda: naive_als(y[:, 0], L), 20)
    print(f"univariate ALS, N = {N}, m = {M}")
    print(f"  package, NNLS path          : {1e3 * t_nnls:8.2f} ms per call")
    print(f"  package, SDP path           : {1e3 * t_sdp:8.2f} ms per call")
    print(f"  naive (loop + fresh cvxpy)  : {1e3 * t_naive:8.2f} ms per call")
    print(f"  ratio naive / NNLS = {t_naive / t_nnls:.1f}x, naive / SDP = {t_naive / t_sdp:.1f}x")


if __name__ == "__main__":
    main()
