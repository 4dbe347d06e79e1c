"""Benchmark: the whole r = 2..15 network selection of Section 4.2.5, against a naive trainer.

Run with ``.venv/bin/python benchmarks/lorenz_selection.py``. Times ``select_network`` for
r = 2..15 (n = 3 lags, 2 restarts, early stopping on the held-out 20 % of the
identification set, at most 1000 Levenberg-Marquardt evaluations per start; prints how each r stopped) on 1 and 2
workers, and a naive baseline in the same run: the same fits with a finite-difference
Jacobian (for a few r, scaled to the full range by parameter count). Not a test.
"""

import time

import numpy as np
from scipy.optimize import least_squares

from ddfilter_lite.direct.lorenz import Network, lag_matrix, select_network, simulate_lorenz


def main():
    d = simulate_lorenz(8000, np.random.default_rng(2022))
    X = lag_matrix(d.y, 3)
    z = d.z[2:]
    cut = 5998
    for workers in (1, 2):
        start = time.perf_counter()
        best, table = select_network(X[:cut], z[:cut], X[cut:], z[cut:], rs=range(2, 16), seed=2022, n_workers=workers)
        print(f"selection r = 2..15 on {workers} worker(s): {time.perf_counter() - start:.1f} s; "
              f"best r = {best.r}, validation RMSE {np.sqrt(table[best.r][0]):.2f}")
        print("  stops: " + ", ".join(f"r={r}: {rep['stop']} ({rep['nfev']} ev)" for r, (_, rep) in table.items()))
    # naive: finite-difference Jacobian, for r = 4, 8, 12, one start each
    rng = np.random.default_rng(0)
    fast, naive = 0.0, 0.0
    for r in (4, 8, 12):
        net = Network(np.zeros(Network.n_params(r, 3)), r, 3, X[:cut].mean(0), X[:cut].std(0), z[:cut].mean(), z[:cut].std())
        Xs = net.standardized(X[:cut])
        target = (z[:cut] - net.mu_out) / net.sd_out
        x0 = rng.normal(0, 0.5, Network.n_params(r, 3))
        t = time.perf_counter()
        least_squares(lambda q: net.raw_output(Xs, q) - target, x0, jac=lambda q: net.jacobian(Xs, q), method="lm",
                      max_nfev=150)
        fast += time.perf_counter() - t
        t = time.perf_counter()
        least_squares(lambda q: net.raw_output(Xs, q) - target, x0, jac="2-point", method="lm", max_nfev=150)
        naive += time.perf_counter() - t
    print(f"three fits (r = 4, 8, 12): exact Jacobian {fast:.2f} s, finite differences {naive:.2f} s, "
          f"ratio {naive / fast:.1f}x")


if __name__ == "__main__":
    main()
