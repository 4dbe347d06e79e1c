"""Experiment's fields validated at construction, and the desired variable z = C2 x in the four-solution comparison."""

import dataclasses
import hashlib

import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import (
    Experiment,
    aerospace_experiment,
    replica_layout,
    run_replica,
    univariate_experiment,
)
from ddfilter_lite.comparison.metrics import baseline_fit
from ddfilter_lite.comparison.montecarlo import replica_rngs, run_experiment
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, stationary_initial

UNI = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
TWO = stationary_initial(LinearStateSpace(A=[[0.9, 0.2], [0.0, 0.7]], C=[[1.0, 0.0]], Q=0.1 * np.eye(2), R=[[0.2]]))
WITH_INPUT = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))


def _digest(res):
    h = hashlib.sha256()
    for k in sorted(res.arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(res.arrays[k]).tobytes())
    h.update(np.asarray(res.failed).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("kwargs, field, match", [
    (dict(name=""), "name", "non-empty string"),
    (dict(model="A=0.9"), "model", "LinearStateSpace"),
    (dict(Sigma_e=np.eye(2)), "Sigma_e", r"shape \(1, 1\)"),
    (dict(Sigma_e=[[-0.5]]), "Sigma_e", "positive semidefinite"),
    (dict(n_id=0), "n_id", "at least 1"),
    (dict(n_id=2.5), "n_id", "whole number"),
    (dict(n_vl=True), "n_vl", "whole number"),
    (dict(u=np.zeros((600, 1))), "u", "no input"),
    (dict(C2=[[1.0, 0.0]]), "C2", r"\(nz, 1\)"),
    (dict(Sigma_x=[[1.0]]), "Sigma_x", "None when z is the whole state"),
    (dict(snr_label="high"), "snr_label", "finite number"),
])
def test_bad_fields_are_refused_by_name(kwargs, field, match):
    base = dict(name="demo", model=UNI, Sigma_e=np.array([[0.5]]), n_id=300, n_vl=300)
    with pytest.raises((TypeError, ValueError), match=f"field {field}: .*{match}"):
        Experiment(**{**base, **kwargs})


def test_bad_fields_of_a_multivariate_experiment():
    base = dict(name="two", model=TWO, Sigma_e=[[0.01]], n_id=300, n_vl=300, C2=[[0.0, 1.0]])
    with pytest.raises(ValueError, match="field Sigma_e: .*symmetric"):
        Experiment(**{**base, "C2": None, "Sigma_e": [[0.01, 0.005], [0.0, 0.01]]})
    with pytest.raises(ValueError, match=r"field Sigma_x: .*shape \(2, 2\)"):
        Experiment(**base, Sigma_x=[[0.01]])
    with pytest.raises(ValueError, match=r"field u: .*shape \(n_id \+ n_vl, nu\) = \(600, 1\).*None"):
        Experiment("in", WITH_INPUT, [[0.5]], 300, 300)
    with pytest.raises(ValueError, match=r"field u: .*\(600, 1\).*shape \(599, 1\)"):
        Experiment("in", WITH_INPUT, [[0.5]], 300, 300, u=np.zeros((599, 1)))
    e = Experiment(**base, Sigma_x=0.01 * np.eye(2))
    assert e.nz == 1 and e.C2.shape == (1, 2) and not e.z_is_state and e.measures_state
    # a scalar Sigma_e for one component, and a 1-D C2 as one row
    assert Experiment("two", TWO, 0.01, 300, 300, C2=[0.0, 1.0]).Sigma_e.shape == (1, 1)


def test_table_7_1_values_are_squared_standard_deviations():
    # Table 7.1 prints standard deviations; the Experiment holds covariances
    e = univariate_experiment("E3")
    assert e.Sigma_e[0, 0] == 0.05265 ** 2 and e.model.Q[0, 0] == 0.1 ** 2 and e.model.R[0, 0] == 0.158 ** 2


# The hashes of 3 replicas (seed 2027) of every array and failure flag of run_experiment, all solutions,
# once per OpenBLAS kernel type (the last bits of a fit depend on it; threadpoolctl's name for it is the key):
# run_experiment(univariate_experiment("E1"), 3, 2027, dir) and the same for aerospace_experiment(); sha256
# over sorted(array name, array bytes) then failed.tobytes() (_digest above). Recorded under
# OPENBLAS_CORETYPE=Haswell and =Prescott (which OpenBLAS reports as "Katmai"), and unset on a CPU where
# OpenBLAS picks SkylakeX. First recorded on the code of commit 5645a0b (before C2 existed); recorded again
# when the OE fit's Gram matrix J'J moved from a general product inside numba to numpy's symmetric rank-k
# update (levenberg._normal_model), which changed the last bits of the fits: E1 under Haswell and Prescott
# kept its hashes, the other four changed. Every other array and flag is checked against C2 = I above.
REFERENCE = {
    "Haswell": {"E1": "73aa5d52063198bfee35cff49579054142253a9503324b603a8a21296ad8e4ec",
                "aerospace": "992304d8061954c4eeda140aa3cc9e4958ea756c23ddaaebcc8f30c7524eb23e"},
    "Katmai": {"E1": "f6177c5d165e94e58ce9f7ecdabac7a481334c478708010713fd5ad3480f4b8a",
               "aerospace": "ef501ed37df061664936da8345cba25adffd57ff3660dec8d6b9ce77f1c5e3f7"},
    "SkylakeX": {"E1": "2aecbad61b237d13e8aec2f1c0a94ad39b9317296a7747ceb8dc98361635ad5d",
                 "aerospace": "097525e7f3ae4bf3224e490461f429fa8602fc748ffbfa1dec48443472f877ec"},
}


def _kernel():
    """The kernel type of numpy's own OpenBLAS (the one the replicas' numbers come from).

    Not the first OpenBLAS loaded: the process may hold SCS's too (numeric_environment loads it, and
    cvxpy does), whose older OpenBLAS names this CPU otherwise ('Barcelona' where numpy's says 'SkylakeX').
    """
    import threadpoolctl

    blas = [i for i in threadpoolctl.threadpool_info() if i.get("internal_api") == "openblas"]
    mine = [i for i in blas if "numpy" in str(i.get("filepath", ""))] or blas
    return mine[0].get("architecture") if mine else None


@pytest.mark.parametrize("make", [lambda: univariate_experiment("E1"), aerospace_experiment], ids=["E1", "aerospace"])
def test_thesis_experiments_unchanged_bit_for_bit(make, tmp_path):
    e = make()
    old = run_experiment(e, 3, 2027, tmp_path, progress=False)
    eye = run_experiment(dataclasses.replace(e, name=f"{e.name}-eye", C2=np.eye(e.model.nx)), 3, 2027, tmp_path,
                         progress=False)
    assert sorted(eye.arrays) == sorted(old.arrays)
    for k in old.arrays:   # C2 = I explicitly: every array identical, NaN where NaN
        assert np.array_equal(eye.arrays[k], old.arrays[k], equal_nan=True), k
    assert np.array_equal(eye.failed, old.failed)
    kernel = _kernel()
    if kernel not in REFERENCE:   # the C2 = I check above ran; the stored hashes are per kernel type
        pytest.skip(f"no hash recorded before C2 existed for OpenBLAS kernel type {kernel!r} "
                    f"(recorded: {sorted(REFERENCE)}); run under OPENBLAS_CORETYPE=Haswell or Prescott")
    assert _digest(old) == REFERENCE[kernel][e.name]   # the same arrays as before C2 existed


def test_partial_desired_variable_in_the_comparison():
    e = Experiment("z=x2", TWO, np.array([[0.01]]), 1500, 1500, C2=np.array([[0.0, 1.0]]), Sigma_x=0.01 * np.eye(2))
    layout = replica_layout(e)
    assert layout["fit_Direct"] == (1,) and layout["theta_Direct"] == (2,) and layout["theta_Standard_QR"] == (6,)
    fits = {k: [] for k in ("Baseline", "Standard QR", "Direct", "Direct ARX")}
    for rng in replica_rngs(3, 4):
        values, failures = run_replica(e, rng, solutions=tuple(fits))
        assert failures == {}
        for k in fits:
            fits[k].append(values[f"fit_{k.replace(' ', '_')}"][0])
    closed = baseline_fit(TWO, e.C2)[0]
    # the Baseline scored as C2 x_hat: its mean over 4 replicas of 1500 validation samples near the closed form
    assert abs(np.mean(fits["Baseline"]) - closed) < 3.0
    # the full-state closed form of x2 is the same number (z = x2 is the second state)
    assert closed == pytest.approx(baseline_fit(TWO)[1])
    # Direct fits z alone, a first-order filter of a second-order signal: it cannot beat the optimal filter on average
    assert np.mean(fits["Direct"]) < np.mean(fits["Baseline"]) + 0.5
    # the Baseline of one replica by hand: C2 times the true model's filter
    tr, _ = e.simulate(replica_rngs(3, 1)[0])
    x_hat = steady_state_kalman(TWO).filter.apply(tr.y)
    z, zh = tr.x[1500:, 1], x_hat[1500:, 1]
    assert fits["Baseline"][0] == pytest.approx(100 * (1 - np.linalg.norm(z - zh) / np.linalg.norm(z - z.mean())))


def test_standard_solutions_need_a_state_measurement():
    e = Experiment("z=x2", TWO, np.array([[0.01]]), 300, 300, C2=np.array([[0.0, 1.0]]))
    with pytest.raises(ValueError, match=r"\['Standard QR'\] identify A and C .* Sigma_x"):
        run_replica(e, np.random.default_rng(0), solutions=("Baseline", "Standard QR"))
    values, failures = run_replica(e, np.random.default_rng(0), solutions=("Baseline", "Direct ARX"))
    assert failures == {} and values["fit_Direct_ARX"].shape == (1,)


def test_refilter_of_a_partial_desired_variable(tmp_path):
    from ddfilter_lite.comparison.experiments import refilter

    e = Experiment("z=x2", TWO, np.array([[0.01]]), 400, 400, C2=np.array([[0.0, 1.0]]), Sigma_x=0.01 * np.eye(2))
    sols = ("Baseline", "Standard QR", "Direct ARX")
    res = run_experiment(e, 3, 9, tmp_path, solutions=sols, progress=False)
    same = refilter(e, res, 9, "record")   # the stored filters scored again as the run scored them: the same fits
    for s in sols:
        np.testing.assert_allclose(same.fit(s), res.fit(s), rtol=1e-12)
    later = refilter(e, res, 9, "validation")
    assert later.experiment == "z=x2[start N_ID]" and all(np.all(np.isfinite(later.fit(s))) for s in sols)
