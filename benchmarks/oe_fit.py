"""Benchmark: one OE fit of the direct filter, against a naive implementation.

Run with ``.venv/bin/python benchmarks/oe_fit.py``. Cases: the univariate example
(N_ID = 6000), a random stable 3-state system with input and the thesis's aerospace
system (both N_ID = 200). The package's fit (lfilter recursions over the common
denominator, exact sensitivity Jacobian) is timed against a naive baseline in the same
run: a per-step Python recursion with a finite-difference Jacobian. Prints the time per
fit, the function evaluations, and the ratio. Not a test.
"""

import time

import numpy as np
from scipy.optimize import least_squares

from ddfilter_lite import thesis_data
from ddfilter_lite.direct.arx import fit_arx
from ddfilter_lite.direct.oe import fit_oe
from ddfilter_lite.foundations.models import (
    LinearStateSpace,
    desired_variable,
    random_model,
    simulate,
    stationary_initial,
)
from ddfilter_lite.standard.identification import IdentificationData


def naive_oe(d):
    nx, nphi = d.nx, d.nx + d.ny + d.nu

    def residuals(vec):
        theta = vec.reshape(nx, nphi)
        z = d.z[0].copy()
        out = np.empty((d.n - 1, nx))
        for k in range(1, d.n):  # one step at a time
            z = theta @ np.concatenate([z, d.y[k], d.u[k - 1]])
            out[k - 1] = d.z[k] - z
        return out.ravel()

    sol = least_squares(residuals, fit_arx(d).theta.ravel(), jac="2-point", method="trf", max_nfev=200)
    return sol


def case(name, model, n, Sigma_e, u_fn, rng, repeat):
    datasets = []
    for _ in range(repeat):
        u = u_fn(rng, n)
        tr = simulate(model, n, rng, u=u)
        datasets.append(IdentificationData(tr.y, desired_variable(tr.x, Sigma_e, rng), u))
    start = time.perf_counter()
    fits = [fit_oe(d, raise_on_failure=False) for d in datasets]
    t_fast = (time.perf_counter() - start) / repeat
    n_naive = max(2, repeat // 5)
    start = time.perf_counter()
    sols = [naive_oe(d) for d in datasets[:n_naive]]
    t_naive = (time.perf_counter() - start) / n_naive
    print(f"{name}: package {1e3 * t_fast:7.1f} ms per fit ({np.mean([f.n_iterations for f in fits]):.0f} evaluations,"
          f" barrier active in {np.mean([f.constrained for f in fits]) * 100:.0f} %); naive {1e3 * t_naive:7.1f} ms"
          f" ({np.mean([s.nfev for s in sols]):.0f} evaluations); ratio {t_naive / t_fast:.1f}x")


def main():
    rng = np.random.default_rng(0)
    uni = thesis_data.load("ch07_univariate")["experiments"]["E3"]
    plant_1 = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[uni["Q"]]], [[uni["R"]]]))
    case("univariate, N_ID = 6000", plant_1, 6000, [[uni["Sigma_e"]]], lambda rng, n: None, rng, 20)
    m3 = random_model(3, 1, 1, np.random.default_rng(3), spectral_radius=0.8)
    m3 = m3.with_initial(np.zeros(3), stationary_initial(LinearStateSpace(m3.A, m3.C, m3.Q, m3.R)).P0)
    case("random 3-state with input, N_ID = 200", m3, 200, 0.02 * np.eye(3),
         lambda rng, n: rng.normal(size=(n, 1)), rng, 40)
    aero = thesis_data.load("ch07_aerospace")
    plant_3 = LinearStateSpace(aero["A"], aero["C"], aero["Q"], aero["R"], B=aero["B"], x0_mean=np.zeros(3),
                               P0=0.1 * np.eye(3))
    k = np.arange(200)[:, None]
    multisine = lambda rng, n: 0.1 * np.sin(2 * np.pi * k * np.arange(1, 8) / n + rng.uniform(0, 6, 7)).sum(
        1, keepdims=True) / 7
    case("aerospace (7.21), N_ID = 200", plant_3, 200, np.array(aero["Sigma_e"]), multisine, rng, 40)


if __name__ == "__main__":
    main()
