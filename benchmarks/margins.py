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
}

# Sites allowed a smaller margin, each with its reason. Keys are "file:function" (line numbers move).
ACCEPTED = {
    "test_direct.py:test_lyapunov_radius_closed_forms_and_gradient":
        "a limit, not a tolerance: rho_L of diag(0.99949, 0.1) is 0.99899 > 0.998 (it tends to rho_max = 0.9995); "
        "a closed form, the same on every kernel",
}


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


def report(runs, threshold=1e-3):
    sites = {}
    for run in runs:
        for r in worst_by_site(run["records"]):
            sites.setdefault(r["site"], {"kind": r["kind"], "test": r["test"], "use": {}})
            sites[r["site"]]["use"][run["kernel"]] = r["use"]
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
    unaccepted = [(s, i) for s, i in over if _function_key({"site": s, "test": i["test"]}) not in ACCEPTED]
    lines += [
        "",
        f"{n_all} assertion sites recorded; {len(shown)} reach a use of {threshold:g} on some kernel (listed);",
        f"{len(over)} reach 0.1, of which {len(unaccepted)} without a stated reason.",
        "",
        "| site | kind | " + " | ".join(kernels) + " | note |",
        "| --- | --- | " + " | ".join("---" for _ in kernels) + " | --- |",
    ]
    for site, info in shown:
        key = _function_key({"site": site, "test": info["test"]})
        uses = " | ".join(f"{info['use'][k]:.2g}" if k in info["use"] else "-" for k in kernels)
        note = ACCEPTED.get(key, "**within 10x**" if max(info["use"].values()) >= 0.1 else "")
        lines.append(f"| `{site}` | {info['kind']} | {uses} | {note} |")
    failures = [f for run in runs for f in run["failures"]]
    if failures:
        lines += ["", "Failures:", ""] + [f"- {f}" for f in failures]
    return "\n".join(lines) + "\n", unaccepted, failures


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kernels", nargs="+", default=["default", "Prescott", "Sandybridge"])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "margins.md")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("files", nargs="*", type=Path, help="test files (default: every numerical test file)")
    args = ap.parse_args(argv)
    files = args.files or numerical_test_files()
    runs = []
    for kernel in args.kernels:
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
