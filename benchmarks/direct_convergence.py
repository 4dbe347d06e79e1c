"""Convergence of every Direct (OE) fit of Chapter 7 at full Monte-Carlo size.

Run with ``.venv/bin/python benchmarks/direct_convergence.py [N_MC [experiments...]]`` (default 1000, all). For
each experiment (E1..E6 and the multivariate example) it simulates the identification data
of every replica from the same seeded streams the Chapter 7 notebooks use
(``SeedSequence([2022, k])``, ``k`` the experiment number, 7 for the multivariate example:
the data of replica ``i`` are the ones ``run_experiment`` fits), runs :func:`fit_oe` and
prints how many fits converged (relative offset <= the tolerance), how the others
stopped, the median and maximum optimality, the evaluations and the share of fits with an
active stability barrier. Not a test: it takes minutes; the tests run a seeded subset.
"""

import sys
import time

import numpy as np
from joblib import Parallel, delayed

from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
from ddfilter_lite.direct.levenberg import OPTIMALITY_TOL
from ddfilter_lite.direct.oe import fit_oe
from ddfilter_lite.standard.identification import IdentificationData


def chunk(name, seeds):
    spec = aerospace_experiment() if name == "aerospace" else univariate_experiment(name)
    out = []
    for ss in seeds:
        tr, z = spec.simulate(np.random.default_rng(ss))
        u = tr.u[: spec.n_id] if spec.model.nu else None
        f = fit_oe(IdentificationData(tr.y[: spec.n_id], z, u), raise_on_failure=False)
        out.append((f.converged, f.optimality, f.gradient_norm, f.n_iterations, f.constrained, f.stable,
                    f.message.split(" (")[0].split(":")[0]))
    return out


def main():
    n_mc = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    print(f"Direct (OE) fits, N_MC = {n_mc}, tolerance on the relative offset {OPTIMALITY_TOL:g}")
    names = sys.argv[2:] or ["E1", "E2", "E3", "E4", "E5", "E6", "aerospace"]
    for name, k in [(nm, 7 if nm == "aerospace" else int(nm[1:])) for nm in names]:
        seeds = np.random.SeedSequence([2022, k]).spawn(n_mc)
        start = time.perf_counter()
        parts = Parallel(n_jobs=2)(delayed(chunk)(name, seeds[i:i + 50]) for i in range(0, n_mc, 50))
        rows = [r for p in parts for r in p]
        conv = np.array([r[0] for r in rows])
        opt = np.array([r[1] for r in rows])
        stops = {}
        for r in rows:
            if not r[0]:
                stops[r[6]] = stops.get(r[6], 0) + 1
        print(f"{name:10s} converged {conv.sum():4d} / {n_mc}; not converged {n_mc - conv.sum()} {stops or ''}; "
              f"optimality median {np.median(opt):.1e}, max {opt.max():.1e}; gradient norm median "
              f"{np.median([r[2] for r in rows]):.1e}; evaluations median {np.median([r[3] for r in rows]):.0f}, "
              f"max {max(r[3] for r in rows)}; barrier active {100 * np.mean([r[4] for r in rows]):.0f} %; "
              f"unstable {sum(not r[5] for r in rows)}; {time.perf_counter() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
