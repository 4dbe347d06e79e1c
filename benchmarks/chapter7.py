"""Benchmark of the Chapter 7 Monte-Carlo study.

Run with ``.venv/bin/python benchmarks/chapter7.py [--full]``. Prints, in one run:

1. seconds per replica per solution (univariate E6, E1 and the multivariate example), with
   the Baseline computed once per experiment and the IV identification shared by the two
   standard solutions, as ``run_replica`` does;
2. the ratio of a replica's cost to the cost of only simulating its data, the median OE
   fit time, and how many of the OE fits converged with their median optimality;
3. the ratio against a naive implementation of the same replica, measured here on every
   fifth record, right after the package's run of the same record: per-step Python loops for
   the filters and the predictor, a cvxpy problem rebuilt at every ALS call, and
   finite-difference Jacobians for OE;
4. with ``--full``: the whole Chapter 7 at full fidelity (6 x 1000 univariate and 1000
   multivariate replicas) on 2 workers, into a temporary folder.

Not a test: timings depend on the machine.
"""

import sys
import tempfile
import time

import cvxpy as cp
import numpy as np
from scipy.optimize import least_squares

from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
from ddfilter_lite.comparison.metrics import filter_fit
from ddfilter_lite.comparison.montecarlo import replica_rngs, run_experiment
from ddfilter_lite.direct.arx import fit_arx
from ddfilter_lite.direct.levenberg import OPTIMALITY_TOL
from ddfilter_lite.direct.oe import fit_oe
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace
from ddfilter_lite.standard.covariance import als_design, autocovariance_least_squares, default_predictor_gain
from ddfilter_lite.standard.identification import IdentificationData, a_instrumental, c_instrumental


def timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def per_solution(spec, rng, base):
    """Times of the steps of one replica (the package's path, as in ``run_replica``).

    The Baseline depends only on the true system: ``base`` is computed once per experiment.
    The IV identification is shared by the two standard solutions.
    """
    t = {}
    (tr, z), t["simulate"] = timed(lambda: spec.simulate(rng))
    u = tr.u if spec.model.nu else None
    d = IdentificationData(tr.y[: spec.n_id], z, u[: spec.n_id] if u is not None else None)
    B = spec.model.B if spec.model.nu else None
    (A, C), t["IV identification (shared)"] = timed(lambda: (a_instrumental(d, B=B), c_instrumental(d)))
    qr, t["Standard QR"] = timed(lambda: steady_state_kalman(
        LinearStateSpace(A, C, spec.model.Q, spec.model.R, B=B), require_observable=False).filter)

    def qhat():
        als = autocovariance_least_squares(A, C, d.y, u=d.u if d.nu else None, B=B)
        return steady_state_kalman(LinearStateSpace(A, C, als.Q, als.R, B=B), require_observable=False).filter

    qh, t["Standard QhatRhat"] = timed(qhat)
    oe, t["Direct"] = timed(lambda: fit_oe(d, raise_on_failure=False))
    arx, t["Direct ARX"] = timed(lambda: fit_arx(d).filter)
    _, t["filter + score (5 filters)"] = timed(
        lambda: [filter_fit(f, tr.y, tr.x, spec.n_id, u) for f in (base, qr, qh, oe.filter, arx)])
    return t, oe


def naive_replica(spec, rng):
    """The same replica with naive building blocks."""
    tr, z = spec.simulate(rng)
    n_id, nx, ny = spec.n_id, spec.model.nx, spec.model.ny
    u = tr.u if spec.model.nu else np.zeros((spec.n, 0))
    d = IdentificationData(tr.y[:n_id], z, u[:n_id] if spec.model.nu else None)
    B = spec.model.B if spec.model.nu else np.zeros((nx, 0))
    A_iv = a_instrumental(d, B=spec.model.B if spec.model.nu else None)
    C_iv = c_instrumental(d)
    # ALS with a per-step predictor loop and a fresh cvxpy problem
    L = default_predictor_gain(A_iv, C_iv)
    x = np.zeros(nx)
    eps = np.empty((n_id, ny))
    for k in range(n_id):
        eps[k] = d.y[k] - C_iv @ x
        x = A_iv @ (x + L @ eps[k]) + B @ u[k]
    m = 15
    b = np.vstack([eps[t:].T @ eps[: n_id - t] / (n_id - t) for t in range(m)]).ravel(order="F")
    design = als_design(A_iv, C_iv, L, m)
    Qv, Rv = cp.Variable((nx, nx), symmetric=True), cp.Variable((ny, ny), symmetric=True)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(design @ cp.hstack([cp.vec(Qv, order="F"), cp.vec(Rv, order="F")])
                                                 - b)), [Qv >> 0, Rv >> 0])
    prob.solve(solver=cp.CLARABEL)
    # OE with a per-step residual loop and finite differences
    nphi = nx + ny + spec.model.nu

    def residuals(vec):
        th = vec.reshape(nx, nphi)
        zz = d.z[0].copy()
        out = np.empty((n_id - 1, nx))
        for k in range(1, n_id):
            zz = th @ np.concatenate([zz, d.y[k], d.u[k - 1]])
            out[k - 1] = d.z[k] - zz
        return out.ravel()

    sol = least_squares(residuals, fit_arx(d).theta.ravel(), jac="2-point", max_nfev=400)
    # the filters, each run one step at a time over the whole record
    filters = [steady_state_kalman(spec.model).filter,
               steady_state_kalman(LinearStateSpace(A_iv, C_iv, spec.model.Q, spec.model.R,
                                                    B=spec.model.B if spec.model.nu else None),
                                   require_observable=False).filter]
    theta_oe = sol.x.reshape(nx, nphi)
    for th in [f.theta for f in filters] + [theta_oe]:
        zz = np.zeros(nx)
        out = np.empty((spec.n, nx))
        for k in range(spec.n):
            zz = th @ np.concatenate([zz, tr.y[k], u[k - 1] if k else np.zeros(spec.model.nu)])
            out[k] = zz
    return sol


def report(spec, n_rep):
    rngs = replica_rngs(2022, n_rep + 1)
    naive_rngs = replica_rngs(2022, n_rep + 1)  # the same records, drawn again for the naive pipeline
    base, t_base = timed(lambda: steady_state_kalman(spec.model).filter)  # once per experiment
    per_solution(spec, rngs[0], base)  # warm-up (the numba kernels, cvxpy's first problem)
    naive_replica(spec, naive_rngs[0])
    # the naive pipeline on every fifth record, timed right after the package on the same record, so
    # that both see the machine in the same state; the ratio compares the two on those records
    every = 5
    runs, naive = [], {}
    for i in range(1, n_rep + 1):
        runs.append(per_solution(spec, rngs[i], base))
        if i % every == 0:
            _, naive[i - 1] = timed(lambda i=i: naive_replica(spec, naive_rngs[i]))
    times, fits = [t for t, _ in runs], [f for _, f in runs]
    mean = {k: np.mean([t[k] for t in times]) for k in times[0]}
    total = sum(mean.values())
    print(f"\n{spec.name}: seconds per replica by step (mean of {n_rep}; Baseline once per experiment: "
          f"{1e3 * t_base:.2f} ms)")
    for k, v in mean.items():
        print(f"  {k:28s} {1e3 * v:8.2f} ms")
    print(f"  {'Direct (OE) fit median':28s} {1e3 * np.median([t['Direct'] for t in times]):8.2f} ms")
    print(f"  {'total':28s} {1e3 * total:8.2f} ms; replica / simulation only = {total / mean['simulate']:.1f}x")
    n_conv = sum(f.converged for f in fits)
    print(f"  Direct: {n_conv} of {len(fits)} OE fits converged (relative offset <= {OPTIMALITY_TOL:g}); "
          f"median optimality {np.median([f.optimality for f in fits]):.2e}, max {max(f.optimality for f in fits):.2e}; "
          f"median {np.median([f.n_iterations for f in fits]):.0f} evaluations")
    paired = np.mean([sum(times[i].values()) for i in naive])
    naive_mean = np.mean(list(naive.values()))
    print(f"  naive replica {1e3 * naive_mean:.0f} ms on {len(naive)} of the records, the package {1e3 * paired:.2f} ms "
          f"on the same: naive / package = {naive_mean / paired:.1f}x")
    return total


def main():
    report(univariate_experiment("E6"), 60)  # 12 naive records: its ratio is the one nearest its target
    report(univariate_experiment("E1"), 10)
    report(aerospace_experiment(), 20)
    if "--full" in sys.argv:
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            for name in ("E1", "E2", "E3", "E4", "E5", "E6"):
                run_experiment(univariate_experiment(name), 1000, seed=[2022, int(name[1:])], results_dir=folder,
                               n_workers=2, chunk_size=100, progress=False)
            mid = time.perf_counter()
            run_experiment(aerospace_experiment(), 1000, seed=[2022, 7], results_dir=folder, n_workers=2,
                           chunk_size=50, progress=False)
            end = time.perf_counter()
        print(f"\nfull Chapter 7 on 2 workers: univariate 6 x 1000 in {mid - start:.0f} s, "
              f"multivariate 1000 in {end - mid:.0f} s, total {end - start:.0f} s")


if __name__ == "__main__":
    main()
