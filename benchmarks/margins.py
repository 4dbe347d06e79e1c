"""Run the numerical tests under several OpenBLAS kernel types and write the margins report.

    .venv/bin/python benchmarks/margins.py [--kernels default Prescott Haswell] [--out tests/margins.md]

For each kernel type the numerical test files run once with ``OPENBLAS_CORETYPE`` set (``default``
leaves OpenBLAS its own choice for this CPU) and ``DDFILTER_MARGINS`` pointing at a record file
(``tests/margins_plugin.py``). The report lists every assertion site whose largest *use* (achieved
error / tolerance; 1 is the edge) reaches 1e-3 on some kernel, with its use on each kernel, and
flags the sites within a factor of 10 of their tolerance (use >= 0.1). A site listed in
``ACCEPTED`` below keeps a smaller margin for a stated reason (a bound that is not a tolerance on
a computed error); the report prints that reason beside it.

Kernel types that this CPU cannot run (SkylakeX without AVX-512, say) make OpenBLAS fall back or
crash; the script reports what each run's OpenBLAS said it used (threadpoolctl).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from margins_plugin import worst_by_site  # noqa: E402

# The tests that compute: everything but the book build, the browser, the teaching tools and the
# lint and layout checks (their assertions are not numerical tolerances).
NOT_NUMERICAL = {
    "test_book.py", "test_execution.py", "test_sitecheck.py", "test_grading.py", "test_teaching.py",
    "test_teaching_tag.py", "test_wheel.py", "test_prose.py", "test_repository.py", "test_architecture.py",
    "test_reference_links.py", "test_margins.py",
    # layout, lint, grading and storage tests: widths, counts, deadlines, hashes; no computed error
    "test_cells.py", "test_glossary.py", "test_build_lock.py", "test_grading_attacks.py", "test_teaching_class.py",
    "test_personal_answers.py", "test_ledger.py", "test_figures.py", "test_figure_lint.py",
}

# Sites allowed a smaller margin, each with its reason. Keys are "file:function" (line numbers move).
# Two kinds qualify, and only when the use is the same on every kernel type (spread below
# SPREAD_LIMIT of the tolerance, so no CPU can move it across the edge):
# - "not a tolerance": an ordering, a count, a structural rank, a deadline or a limit, where
#   "use" (a ratio of the two sides) measures nothing about accuracy;
# - "sampling bound": a seeded Monte-Carlo statistic against its truth, whose tolerance is a
#   sampling bound (a few standard errors, or a brute-force grid's step); a correct estimator sits
#   within a few tenths of such a bound by design, and the seed makes the value a constant.
_NOT_TOL = "not a tolerance: an ordering, count, rank, deadline or limit; exact on every kernel"
_SAMPLING = ("sampling bound: a seeded Monte-Carlo statistic (or a brute-force grid) against its truth; the "
             "same value on every kernel")
ACCEPTED = {
    "test_direct.py:test_lyapunov_radius_closed_forms_and_gradient":
        "not a tolerance: a limit, rho_L of diag(0.99949, 0.1) = 0.99899 > 0.998 (it tends to rho_max = 0.9995)",
    "test_determinism.py:test_a_run_killed_mid_chunk_resumes_to_the_uninterrupted_results":
        "not a tolerance: a hang guard's deadline (the clock's value)",
    "test_determinism.py:test_a_study_killed_mid_chunk_resumes_to_the_uninterrupted_results":
        "not a tolerance: a hang guard's deadline (the clock's value)",
    "test_engine.py:test_no_worker_outlives_a_sigkilled_two_worker_run_by_10_s":
        "not a tolerance: a count of worker processes and a deadline",
    "test_engine.py:test_a_lock_held_by_an_exited_but_unreaped_process_is_taken_over":
        "not a tolerance: a hang guard's deadline (the clock's value)",
    "test_equations_ch03.py:test_eq_3_2_to_3_11_simulated_noises_and_initial_state_have_the_assumed_moments":
        _SAMPLING,
    "test_crosskernel.py:test_chapter_7_gives_the_same_verdicts_and_printed_numbers_under_two_kernel_types":
        "not a tolerance: a count of the rows the pages judge (at least 30)",
    "test_crosskernel.py:test_quantile_standard_error_matches_the_sampling_spread": _SAMPLING,
    "test_crosskernel.py:test_stability_shares_agree_within_their_binomial_error":
        "not a tolerance: inputs placed on purpose near the rule's edge (6 points against 6.6)",
    "test_covariance.py:test_rule_returns_the_unconstrained_min_norm_solution_when_it_is_psd": _NOT_TOL,
    "test_covariance.py:test_rank_deficient_design_gets_the_min_norm_rule_and_says_so": _NOT_TOL,
    "test_scales.py:test_fig_2_3_thresholds_decide_both_hypotheses": _NOT_TOL,
    "test_evidence_univariate.py:test_estimate_spreads_follows_the_order_of_names": _NOT_TOL,
    "test_claims.py:test_the_shipped_registry_is_valid_and_covers_every_chapter": _NOT_TOL,
    "test_claims.py:test_consistent_with_and_max_z_within":
        "a normal quantile compared with its four printed decimals (2.5758); the same on every kernel",
    "test_direct.py:test_stability_barrier_keeps_the_filter_stable": _NOT_TOL,
    "test_gh.py:test_rmse_grid_equals_gh_filter_at_every_stable_pair_bit_for_bit": _NOT_TOL,
    "test_scales.py:test_interval_brute_force": _SAMPLING,
    "test_subspace.py:test_the_filter_is_written_in_the_basis_of_z_and_reaches_the_baseline": _SAMPLING,
    "test_subspace.py:test_n4sid_agrees_with_instrumental_variables_on_the_poles": _SAMPLING,
    "test_subspace.py:test_deterministic_and_stochastic_parts_are_consistent": _SAMPLING,
    "test_chapter_functions.py:test_oe_residual_autocorrelation_matches_simulation_univariate": _SAMPLING,
    "test_chapter_functions.py:test_oe_residual_autocorrelation_matches_simulation_and_the_oe_fit_three_states":
        _SAMPLING,
    "test_evidence_univariate.py:test_estimate_spreads_follows_the_order_of_names:approx": _SAMPLING,
    "test_moment_checks.py:test_conditional_mean_has_the_closed_form_mse_and_the_least": _SAMPLING,
    "test_moment_checks.py:test_gaussian_and_empirical_standard_errors_agree_for_gaussian_draws": _SAMPLING,
    "test_identification.py:test_multivariate_iv_with_known_and_estimated_B": _SAMPLING,
    "test_bayes_and_residuals.py:test_covariance_standard_error_by_simulation": _SAMPLING,
    "test_scales.py:test_simulated_readings_statistics": _SAMPLING,
    "test_covariance.py:test_sample_autocovariances_converge_to_the_design": _SAMPLING,
    "test_lorenz.py:test_noise_levels_and_lag_matrix": _SAMPLING,
    "test_polynomial.py:test_a_long_record_reaches_the_baseline_with_the_right_order": _SAMPLING,
    "test_evidence_multivariate.py:test_tukey_share_by_hand_and_normal_closed_form": _SAMPLING,
    "test_early_checks.py:test_transition_form_means_match_the_recursion_and_catch_a_wrong_mean":
        "sampling bound: z-scores of 3000 seeded records' sample means against (3.20)-(3.21), below 4.5; the same "
        "value on every kernel",
    "test_early_checks.py:test_the_prediction_error_fit_converges_like_one_over_root_n": _SAMPLING,
    "test_early_checks.py:test_the_least_squares_ar1_estimate_reaches_the_cramer_rao_bound": _SAMPLING,
    "test_early_checks.py:test_mismatched_gains_against_a_brute_force_run_of_the_filter":
        "not a tolerance: an ordering, a grid's own best pair is the minimum of its column (equal by construction)",
}
#: Largest spread of a site's use across kernel types that still counts as "the same on every kernel".
SPREAD_LIMIT = 1e-6


def numerical_test_files():
    return sorted(p for p in (ROOT / "tests").glob("test_*.py") if p.name not in NOT_NUMERICAL)


def run_kernel(kernel, files, workers):
    env = dict(os.environ)
    env.pop("OPENBLAS_CORETYPE", None)
    if kernel != "default":
        env["OPENBLAS_CORETYPE"] = kernel
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    with tempfile.TemporaryDirectory() as tmp:
        record = Path(tmp) / "margins.jsonl"
        env["DDFILTER_MARGINS"] = str(record)
        arch = subprocess.run(
            [sys.executable, "-c", "import numpy, threadpoolctl; "
             "print(threadpoolctl.threadpool_info()[0].get('architecture'))"],
            env=env, capture_output=True, text=True).stdout.strip()
        started = time.time()
        proc = subprocess.run(
            [sys.executable, "-m", "pytest", *map(str, files), "-q", "-p", "no:cacheprovider", "-n", str(workers)],
            env=env, cwd=ROOT, capture_output=True, text=True)
        seconds = time.time() - started
        records = [json.loads(line) for line in record.read_text().splitlines()] if record.exists() else []
    tail = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else proc.stderr[-500:]
    return {"kernel": kernel, "architecture": arch, "returncode": proc.returncode, "summary": tail,
            "seconds": seconds, "records": records,
            "failures": [line for line in proc.stdout.splitlines() if line.startswith("FAILED")]}


def _function_key(record):
    test = record["test"].split("::")[-1].split("[")[0]
    return f"{record['site'].split('/')[-1].split(':')[0]}:{test}"


def _spread(info):
    return max(info["use"].values()) - min(info["use"].values())


def _accepted(site, info):
    """The stated reason a site may keep less than a tenfold margin, or None."""
    key = _function_key({"site": site, "test": info["test"]})
    reason = ACCEPTED.get(f"{key}:{info['kind']}", ACCEPTED.get(key))
    if reason is None:
        return None
    if reason.startswith("not a tolerance"):   # an ordering, count or deadline: its spread measures no accuracy
        return reason
    if len(info["use"]) < 2 or _spread(info) > SPREAD_LIMIT:
        return None
    return reason


def report(runs, threshold=1e-3):
    sites = {}
    for run in runs:
        for r in worst_by_site(run["records"]):
            sites.setdefault(r["site"], {"kind": r["kind"], "test": r["test"], "use": {}})
            sites[r["site"]]["use"][run["kernel"]] = r["use"]
    # a whole-suite record file (--records) holds the non-numerical files too: they are left out here
    sites = {k: v for k, v in sites.items() if k.split("/")[-1].split(":")[0] not in NOT_NUMERICAL}
    rows = sorted(sites.items(), key=lambda kv: -max(kv[1]["use"].values()))
    kernels = [run["kernel"] for run in runs]
    lines = [
        "# Margins of the numerical assertions",
        "",
        "Written by `benchmarks/margins.py` (do not edit by hand). *Use* is an assertion's achieved error",
        "divided by its tolerance (`tests/margins_plugin.py`): 1 is the edge, and the project asks for at",
        "most 0.1 (a tenfold margin) on every kernel type. Each column is one run of the numerical tests",
        "with that `OPENBLAS_CORETYPE`.",
        "",
        "| run | OpenBLAS kernels used | result | seconds |",
        "| --- | --- | --- | --- |",
    ]
    for run in runs:
        lines.append(f"| {run['kernel']} | {run['architecture']} | {run['summary']} | {run['seconds']:.0f} |")
    n_all = len(rows)
    shown = [(site, info) for site, info in rows if max(info["use"].values()) >= threshold]
    over = [(site, info) for site, info in rows if max(info["use"].values()) >= 0.1]
    unaccepted = [(s, i) for s, i in over if _accepted(s, i) is None]
    lines += [
        "",
        f"{n_all} assertion sites recorded; {len(shown)} reach a use of {threshold:g} on some kernel (listed);",
        f"{len(over)} reach 0.1, of which {len(unaccepted)} without a stated reason.",
        "",
        "*Spread* is the largest minus the smallest use over the kernel types: how far another CPU moved",
        "the achieved value, in units of the tolerance.",
        "",
        "| site | kind | " + " | ".join(kernels) + " | spread | note |",
        "| --- | --- | " + " | ".join("---" for _ in kernels) + " | --- | --- |",
    ]
    for site, info in shown:
        uses = " | ".join(f"{info['use'][k]:.2g}" if k in info["use"] else "-" for k in kernels)
        note = ""
        if max(info["use"].values()) >= 0.1:
            note = _accepted(site, info) or "**within 10x**"
        lines.append(f"| `{site}` | {info['kind']} | {uses} | {_spread(info):.1g} | {note} |")
    failures = [f for run in runs for f in run["failures"]]
    if failures:
        lines += ["", "Failures:", ""] + [f"- {f}" for f in failures]
    return "\n".join(lines) + "\n", unaccepted, failures


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kernels", nargs="+", default=["default", "Prescott", "Sandybridge"])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "margins.md")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--records", nargs="+", metavar="KERNEL=FILE",
                    help="make the report from record files of runs already made (e.g. the whole suite run by "
                         "./run test with DDFILTER_MARGINS=FILE, once per OPENBLAS_CORETYPE) instead of running")
    ap.add_argument("files", nargs="*", type=Path, help="test files (default: every numerical test file)")
    args = ap.parse_args(argv)
    files = args.files or numerical_test_files()
    runs = []
    for item in args.records or []:
        kernel, path = item.split("=", 1)
        records = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
        runs.append({"kernel": kernel, "architecture": "(recorded)", "summary": f"{len(records)} records from {path}",
                     "seconds": 0.0, "records": records, "failures": []})
    for kernel in [] if args.records else args.kernels:
        run = run_kernel(kernel, files, args.workers)
        print(f"{kernel:12s} ({run['architecture']}): {run['summary']} in {run['seconds']:.0f} s", flush=True)
        runs.append(run)
    text, unaccepted, failures = report(runs)
    args.out.write_text(text)
    print(f"wrote {args.out}: {len(unaccepted)} sites within 10x without a reason, {len(failures)} failures")
    for site, info in unaccepted:
        print(f"  {site}: " + ", ".join(f"{k} {v:.2g}" for k, v in info["use"].items()))
    return 1 if unaccepted or failures else 0


if __name__ == "__main__":
    sys.exit(main())
