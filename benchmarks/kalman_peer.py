"""Benchmark: the time-varying Kalman filter on one long record, against the peer a student knows.

Run with ``.venv/bin/python benchmarks/kalman_peer.py`` after installing the benchmark's own
dependency (filterpy, pinned): ``.venv/bin/python -m pip install -r benchmarks/requirements.txt``.

One record of N = 20,000 samples of the thesis's 3-state aerospace plant (7.21) without its
input (filterpy's ``rts_smoother`` has none), from the initial condition x0 = 0, P0 = 0.1 I. Measured in one run, each after a
warm-up call (imports, the first compilation of the numba kernels or their load from the cache):

* the package: ``kalman_filter``, ``kalman_filter_many`` on the one record, and ``rts_smoother``;
* the peer: filterpy 2.0's ``KalmanFilter.batch_filter`` (``update_first=True``, the package's
  time convention: the prior of the state at the first reading), and for the smoother its
  ``batch_filter`` followed by ``rts_smoother``;
* a naive baseline: the textbook recursion as a per-step numpy loop (``inv``, Joseph form);
* the floor: simulating the record itself (``simulate``), what producing the data costs.

The package's estimates and covariances must agree with filterpy's and the naive loop's to
1e-12 (relative to the largest entry); the script asserts it and prints the differences.
Prints the time per call and the ratios. Not a test: timings depend on the machine.
"""

import time

import numpy as np
from filterpy.kalman import KalmanFilter as PeerFilter

from ddfilter_lite import thesis_data
from ddfilter_lite.foundations.kalman import kalman_filter, kalman_filter_many
from ddfilter_lite.foundations.models import LinearStateSpace, simulate
from ddfilter_lite.foundations.smoother import rts_smoother

N = 20_000
TOL = 1e-12


def plant():
    aero = thesis_data.load("ch07_aerospace")
    return LinearStateSpace(aero["A"], aero["C"], aero["Q"], aero["R"], x0_mean=np.zeros(3), P0=0.1 * np.eye(3))


def peer(model, y, smooth=False):
    """filterpy: update first (the prior at the first reading is the model's x0, P0), then predict."""
    kf = PeerFilter(dim_x=model.nx, dim_z=model.ny)
    kf.F, kf.H, kf.Q, kf.R = model.A, model.C, model.Q, model.R
    kf.x, kf.P = model.x0_mean.copy(), model.P0.copy()
    means, covs, _, _ = kf.batch_filter(y, update_first=True)
    if smooth:
        return kf.rts_smoother(means, covs)[:2]
    return means, covs


def naive(model, y):
    """The textbook recursion, one numpy call per operation and step."""
    A, C, Q, R = model.A, model.C, model.Q, model.R
    x, P = model.x0_mean.copy(), model.P0.copy()
    eye = np.eye(model.nx)
    xs, Ps = np.empty((len(y), model.nx)), np.empty((len(y), model.nx, model.nx))
    for k in range(len(y)):
        S = C @ P @ C.T + R
        K = P @ C.T @ np.linalg.inv(S)
        x = x + K @ (y[k] - C @ x)
        IKC = eye - K @ C
        P = IKC @ P @ IKC.T + K @ R @ K.T
        xs[k], Ps[k] = x, P
        x, P = A @ x, A @ P @ A.T + Q
    return xs, Ps


def timed(fn, repeat):
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def difference(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, float(np.max(np.abs(b)))))


def main():
    model = plant()
    rng = np.random.default_rng(2022)
    y = simulate(model, N, rng).y

    res = kalman_filter(model, y)
    many, _ = kalman_filter_many(model, y[None])
    smooth = rts_smoother(model, y)
    fx, fP = peer(model, y)
    sx, sP = peer(model, y, smooth=True)
    nx_, nP = naive(model, y)
    diffs = {"filter vs filterpy, x": difference(res.x_filt, fx), "filter vs filterpy, P": difference(res.P_filt, fP),
             "many vs filter, x": difference(many[0], res.x_filt),
             "smoother vs filterpy, x": difference(smooth.x_smooth, sx),
             "smoother vs filterpy, P": difference(smooth.P_smooth, sP),
             "filter vs naive loop, x": difference(res.x_filt, nx_), "filter vs naive loop, P": difference(res.P_filt, nP)}
    for name, d in diffs.items():
        assert d <= TOL, f"{name}: relative difference {d:.2e} > {TOL:g}"

    t_filter = timed(lambda: kalman_filter(model, y), 20)
    t_many = timed(lambda: kalman_filter_many(model, y[None]), 20)
    t_smooth = timed(lambda: rts_smoother(model, y), 20)
    t_peer = timed(lambda: peer(model, y), 3)
    t_peer_smooth = timed(lambda: peer(model, y, smooth=True), 3)
    t_naive = timed(lambda: naive(model, y), 3)
    t_floor = timed(lambda: simulate(model, N, np.random.default_rng(1)), 20)

    print(f"time-varying Kalman filter, aerospace plant (7.21): nx = {model.nx}, ny = {model.ny}, nu = {model.nu}, "
          f"N = {N}")
    print("agreement (max |difference| / max(1, max |reference|)):")
    for name, d in diffs.items():
        print(f"  {name:26s}: {d:.1e}")
    print(f"  package kalman_filter             : {1e3 * t_filter:8.2f} ms per record")
    print(f"  package kalman_filter_many (R = 1): {1e3 * t_many:8.2f} ms")
    print(f"  package rts_smoother              : {1e3 * t_smooth:8.2f} ms")
    print(f"  filterpy batch_filter             : {1e3 * t_peer:8.2f} ms")
    print(f"  filterpy batch_filter + smoother  : {1e3 * t_peer_smooth:8.2f} ms")
    print(f"  naive numpy loop                  : {1e3 * t_naive:8.2f} ms")
    print(f"  floor: simulating the record      : {1e3 * t_floor:8.2f} ms")
    print(f"  ratio filterpy / kalman_filter = {t_peer / t_filter:.1f}x, filterpy / kalman_filter_many = "
          f"{t_peer / t_many:.1f}x, filterpy (with smoother) / rts_smoother = {t_peer_smooth / t_smooth:.1f}x")
    print(f"  ratio naive / kalman_filter = {t_naive / t_filter:.1f}x; kalman_filter / floor = {t_filter / t_floor:.1f}x")


if __name__ == "__main__":
    main()
