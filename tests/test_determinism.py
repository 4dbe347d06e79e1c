"""Same seed, same bits: the Chapter 7 runs and the studies do not depend on workers, chunking, order, or an interruption.

Every experiment the runner serves runs a few replicas with 1 and 2 workers, three chunk
sizes and two orders of experiments in one process: E1 to E6 of Table 7.1, a record too
short for the ALS lags (E1@N20, where Standard QhatRhat fails), the multivariate aerospace
example (whose ALS design is rank deficient), its two variants (no barrier, filters started
at ``N_ID``) and the smallest record of each sweep of Chapter 7 (E6@N50, aerospace@N100).
Every stored array, failure flag and failure message must be bit-identical, and
:func:`refilter` must give the run of the variant it stands for. The studies beyond the
thesis (:func:`run_study` with the B-estimated and partial-state replicas, failures
included) get the same checks, and :func:`run_replicas` with the rank-deficient multivariate
ALS is run with 1 and 2 workers. A run killed with SIGKILL in the middle of a chunk must
resume to the results of an uninterrupted run, for both runners. The book build must not
depend on the user's matplotlib cache, and its report must record the BLAS, the LAPACK and
the CPU beside the package versions.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import aerospace_experiment, refilter, univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_experiment, run_replicas
from ddfilter_lite.comparison.open_questions import estimate_b_replica, partial_state_replica
from ddfilter_lite.comparison.studies import run_study
from ddfilter_lite.standard.covariance import autocovariance_least_squares
from ddfilter_lite.standard.identification import a_instrumental, c_instrumental

ROOT = Path(__file__).resolve().parents[1]
SEED = [13, 7]
N_MC = 3
EXPERIMENTS = {
    **{name: (lambda name=name: univariate_experiment(name)) for name in ("E1", "E2", "E3", "E4", "E5", "E6")},
    "E1@N20": lambda: univariate_experiment("E1", n_id=20),  # too short for the ALS lags: failures
    "E6@N50": lambda: univariate_experiment("E6", n_id=50),  # the smallest record of the univariate sweep
    "aerospace": aerospace_experiment,
    "aerospace[no barrier]": lambda: aerospace_experiment().variant(direct_barrier=False),
    "aerospace[start N_ID]": lambda: aerospace_experiment().variant(filter_start="validation"),
    "aerospace@N100": lambda: aerospace_experiment(n_id=100),  # the smallest record of the multivariate sweep
}


def run(name, folder, workers=1, chunk=N_MC, n_mc=N_MC):
    return run_experiment(EXPERIMENTS[name](), n_mc, SEED, folder, n_workers=workers, chunk_size=chunk,
                          progress=False)


def assert_bit_identical(a, b, what):
    """Every array, failure flag and message of two results (ExperimentResults or StudyResults) bit for bit."""
    assert getattr(a, "solutions", None) == getattr(b, "solutions", None), what
    assert sorted(a.arrays) == sorted(b.arrays), what
    for key in a.arrays:
        assert a.arrays[key].shape == b.arrays[key].shape, (what, key)
        assert a.arrays[key].tobytes() == b.arrays[key].tobytes(), (
            f"{what}: {key} differs by up to {np.nanmax(np.abs(a.arrays[key] - b.arrays[key]))}")
    assert a.failed.tobytes() == b.failed.tobytes(), (what, "failed")
    assert np.array_equal(a.messages, b.messages), (what, "messages")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One run per experiment, 1 worker, one chunk, in the order of EXPERIMENTS."""
    folder = tmp_path_factory.mktemp("reference")
    return {name: run(name, folder) for name in EXPERIMENTS}


def test_the_cases_cover_failures_and_the_rank_deficient_als(reference):
    assert all(EXPERIMENTS[name]().name == name for name in EXPERIMENTS)  # the stored runs never mix
    assert reference["E1@N20"].failed.any(), "no failure among the replicas: the failure path is not covered"
    assert any(reference[n].failed.sum() < reference[n].failed.size for n in reference)
    q = reference["aerospace"].arrays["Q"]
    assert np.isfinite(q).any()  # the multivariate Standard QhatRhat (rank 4 of 7) produced estimates


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_worker_count_and_chunking_do_not_change_a_bit(reference, name, tmp_path):
    assert_bit_identical(reference[name], run(name, tmp_path / "c2", chunk=2), f"{name}: 1 worker, chunks of 2")
    assert_bit_identical(reference[name], run(name, tmp_path / "w2", workers=2, chunk=1),
                         f"{name}: 2 workers, chunks of 1")


def test_the_order_of_experiments_in_a_process_does_not_change_a_bit(reference, tmp_path):
    for name in reversed(list(EXPERIMENTS)):
        assert_bit_identical(reference[name], run(name, tmp_path, chunk=1), f"{name} after the others")


def kill_after_first_chunk(script, stored, what):
    """Run ``script`` in a fresh interpreter and SIGKILL it once ``stored()`` sees a finished chunk."""
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 600   # a hang guard: a loaded machine is slow, never this slow
        while not stored():
            assert proc.poll() is None, f"the {what} ended before its first chunk was seen"
            assert time.monotonic() < deadline, "no chunk stored within 600 s"
            time.sleep(0.02)
        assert proc.poll() is None, f"the {what} finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL


def test_a_run_killed_mid_chunk_resumes_to_the_uninterrupted_results(reference, tmp_path):
    n_mc, chunk = 6, 2
    script = textwrap.dedent(f"""
        from ddfilter_lite.comparison.experiments import aerospace_experiment
        from ddfilter_lite.comparison.montecarlo import run_experiment
        run_experiment(aerospace_experiment(), {n_mc}, {SEED}, {str(tmp_path)!r}, chunk_size={chunk}, progress=False)
    """)
    kill_after_first_chunk(script, lambda: list(tmp_path.glob("*/replicas_*.npz")), "run")
    (folder,) = list(tmp_path.iterdir())
    stored = sorted(p.name for p in folder.glob("replicas_*.npz"))
    assert 1 <= len(stored) < n_mc // chunk, stored  # killed in the middle: some chunks, not all
    # a stray temporary file, as a kill during a write would leave, is never read
    (folder / ".replicas_000004_000006.12345-deadbeef.tmp").write_bytes(b"half a chunk")
    resumed = run_experiment(aerospace_experiment(), n_mc, SEED, tmp_path, chunk_size=chunk, progress=False)
    whole = run("aerospace", tmp_path.parent / "uninterrupted", n_mc=n_mc, chunk=3)
    assert_bit_identical(whole, resumed, "killed and resumed")
    assert_bit_identical(reference["aerospace"], type(resumed)(
        resumed.experiment, resumed.solutions, {k: v[:N_MC] for k, v in resumed.arrays.items()},
        resumed.failed[:N_MC], resumed.messages[:N_MC]), "first replicas of a longer run")


def test_refilter_gives_the_run_of_the_variant_bit_for_bit(reference):
    """The stored filters scored again with the other start are the variant's own run, both ways."""
    spec = aerospace_experiment()
    late = refilter(spec, reference["aerospace"], SEED, "validation")
    assert late.experiment == "aerospace[start N_ID]"
    assert_bit_identical(reference["aerospace[start N_ID]"], late, "refilter to N_ID against the variant's run")
    back = refilter(spec.variant(filter_start="validation"), reference["aerospace[start N_ID]"], SEED, "record")
    assert_bit_identical(reference["aerospace"], back, "refilter back to the record start")
    short = univariate_experiment("E1", n_id=20)  # failed solutions stay failed, with their messages
    assert_bit_identical(reference["E1@N20"], refilter(short.variant(filter_start="validation"),
                         refilter(short, reference["E1@N20"], SEED, "validation"), SEED, "record"), "E1@N20 round trip")


# --- the studies beyond the thesis (run_study) and run_replicas -------------------------

STUDIES = {  # name: (replica, args)
    "estimate-b@N40": (estimate_b_replica, (aerospace_experiment(n_id=40),)),  # N4SID fails in every replica
    "partial-state@N100": (partial_state_replica, (aerospace_experiment(n_id=100), [0.0, 1.0, 0.0])),
    "partial-state@N60": (partial_state_replica, (aerospace_experiment(n_id=60), [1.0, 0.0, 0.0])),  # raises
}


def study(name, folder, workers=1, chunk=N_MC, n_mc=N_MC):
    replica, args = STUDIES[name]
    return run_study(name, replica, n_mc, SEED, folder, args=args, n_workers=workers, chunk_size=chunk,
                     progress=False)


def test_studies_do_not_depend_on_workers_chunks_or_order(tmp_path):
    ref = {name: study(name, tmp_path / "ref") for name in STUDIES}  # one chunk each, in this order
    assert ref["estimate-b@N40"]["failed_Standard_N4SID"].all()  # solution failures are stored flags
    assert not ref["estimate-b@N40"]["failed_Standard_QhatRhat_B_estimated"].any()  # its full-Q ALS ran
    assert ref["partial-state@N60"].failure_counts() == {"ValueError": N_MC}  # replicas that raise
    assert "too few samples (60)" in ref["partial-state@N60"].messages[0]
    assert not ref["partial-state@N100"].failed.any()
    for name in reversed(list(STUDIES)):
        assert_bit_identical(ref[name], study(name, tmp_path / "c2", chunk=2), f"{name}: chunks of 2, other order")
    for name in STUDIES:
        assert_bit_identical(ref[name], study(name, tmp_path / "w2", workers=2, chunk=1), f"{name}: 2 workers")


def test_a_study_killed_mid_chunk_resumes_to_the_uninterrupted_results(tmp_path, tmp_path_factory):
    n_mc, chunk, name = 6, 2, "estimate-b@N40"
    script = textwrap.dedent(f"""
        from ddfilter_lite.comparison.experiments import aerospace_experiment
        from ddfilter_lite.comparison.open_questions import estimate_b_replica
        from ddfilter_lite.comparison.studies import run_study
        run_study({name!r}, estimate_b_replica, {n_mc}, {SEED}, {str(tmp_path)!r},
                  args=(aerospace_experiment(n_id=40),), chunk_size={chunk}, progress=False)
    """)

    def stored():
        return sorted(p.name for p in tmp_path.glob("*/replicas_*.npz") if not p.name.endswith(".tmp.npz"))

    kill_after_first_chunk(script, stored, "study")
    assert 1 <= len(stored()) < n_mc // chunk, stored()  # killed in the middle: some chunks, not all
    (folder,) = list(tmp_path.iterdir())
    (folder / "replicas_000004_000006.tmp.npz").write_bytes(b"half a chunk")  # as a kill during a write leaves
    resumed = study(name, tmp_path, chunk=chunk, n_mc=n_mc)
    whole = study(name, tmp_path_factory.mktemp("uninterrupted-study"), chunk=3, n_mc=n_mc)
    assert_bit_identical(whole, resumed, "killed and resumed")


def rank_deficient_als(rng, i):
    """Standard QhatRhat's ALS on one aerospace record: full Q from one output (rank 4 for 7 unknowns)."""
    spec = aerospace_experiment()
    data, _ = spec.identification(rng)
    B = spec.model.B
    als = autocovariance_least_squares(a_instrumental(data, B=B), c_instrumental(data), data.y, u=data.u, B=B)
    return {"Q": als.Q, "R": als.R, "Q_ls": als.Q_ls, "R_ls": als.R_ls, "rank": (als.rank, als.n_params),
            "selection": als.selection}


def test_run_replicas_of_the_rank_deficient_als_do_not_depend_on_the_workers():
    one = run_replicas(rank_deficient_als, N_MC, SEED, progress=False)
    assert one.n_failed == 0, one.failures
    assert {(r["rank"], r["selection"]) for r in one.results} == {((4, 7), "min-norm")}
    two = run_replicas(rank_deficient_als, N_MC, SEED, progress=False, n_workers=2)
    assert one.failures == two.failures
    for i, (a, b) in enumerate(zip(one.results, two.results, strict=True)):
        assert sorted(a) == sorted(b)
        for key in ("Q", "R", "Q_ls", "R_ls"):
            assert a[key].tobytes() == b[key].tobytes(), (
                f"replica {i}: {key} differs by up to {np.max(np.abs(a[key] - b[key]))}")


# --- the build does not depend on the user's caches ------------------------------------


PLOT_CELL = (
    "import matplotlib\nmatplotlib.rcParams['mathtext.fontset'] = 'stix'\n"
    "matplotlib.rcParams['font.family'] = 'STIXGeneral'\n"
    "import matplotlib.pyplot as plt\nfig, ax = plt.subplots()\nax.plot([0, 1], [0, 1])\n"
    "ax.set_title(r'$\\hat Q$ and $\\hat R$')\nfig.savefig('plot.png')\nplt.close(fig)\n")


def tiny_repo(tmp_path):
    """A one-notebook book that draws a figure in the STIX fonts, as the chapters' mathtext does."""
    root = tmp_path / "repo"
    (root / "notebooks").mkdir(parents=True)
    (root / "book").mkdir()
    (root / "_config.yml").write_text("title: t\nexecute:\n  execute_notebooks: 'off'\n")
    (root / "_toc.yml").write_text("format: jb-book\nroot: book/index\nchapters:\n  - file: notebooks/plot\n")
    (root / "book" / "index.md").write_text("# Index\n")
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [nbformat.v4.new_markdown_cell("# plot"),
                nbformat.v4.new_code_cell(PLOT_CELL + "print(matplotlib.get_cachedir())")]
    nbformat.write(nb, root / "notebooks" / "plot.ipynb")
    return root


def broken_home(tmp_path):
    """A home whose matplotlib font list lacks the STIX fonts (as one rebuilt while the environment was
    being replaced), plus a matplotlibrc with bad values."""
    home = tmp_path / "home"
    fresh = tmp_path / "fresh-mpl"
    subprocess.run([sys.executable, "-c", "import matplotlib.pyplot"], check=True, capture_output=True,
                   env={**os.environ, "MPLCONFIGDIR": str(fresh)})
    (fontlist,) = fresh.glob("fontlist-*.json")
    fonts = json.loads(fontlist.read_text())
    fonts["ttflist"] = [f for f in fonts["ttflist"] if "STIX" not in f["name"]]
    (home / ".cache" / "matplotlib").mkdir(parents=True)
    (home / ".cache" / "matplotlib" / fontlist.name).write_text(json.dumps(fonts))
    (home / ".config" / "matplotlib").mkdir(parents=True)
    (home / ".config" / "matplotlib" / "matplotlibrc").write_text("font.family: NoSuchFont\nbackend: NoSuchBackend\n")
    return home


def test_a_broken_user_font_cache_does_not_reach_the_build(tmp_path, monkeypatch):
    from booktools import build

    home = broken_home(tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("MPLCONFIGDIR", "XDG_CACHE_HOME", "XDG_CONFIG_HOME")}
    # the control: with the user's caches, the plot prints findfont warnings on stderr (a failed book)
    control = subprocess.run([sys.executable, "-c", PLOT_CELL], capture_output=True, text=True, cwd=tmp_path,
                             env={**env, "HOME": str(home), "MPLBACKEND": "agg"})
    assert "findfont: Font family 'STIXGeneral' not found" in control.stderr, control.stderr
    monkeypatch.setenv("HOME", str(home))
    for name in ("MPLCONFIGDIR", "XDG_CACHE_HOME", "XDG_CONFIG_HOME"):
        monkeypatch.delenv(name, raising=False)
    root = tiny_repo(tmp_path)
    report = build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None)
    assert [r.error for r in report.notebooks] == [None]
    nb = nbformat.read(report.site / "notebooks" / "plot.ipynb", as_version=4)
    outputs = nb.cells[1].outputs
    assert not [o for o in outputs if o.output_type == "stream" and o.name == "stderr"], outputs
    (out,) = [o for o in outputs if o.output_type == "stream"]
    cachedir = Path(out.text.strip())
    assert cachedir == build.tool_cache_dirs(tmp_path / "_build")["MPLCONFIGDIR"]
    assert home not in cachedir.parents


def test_the_build_report_records_the_blas_and_the_cpu_beside_the_versions(tmp_path):
    from threadpoolctl import threadpool_info

    from booktools import build

    path = tmp_path / "book" / "build_report.md"
    build.write_run_report(path, [build.NotebookRun("ch07_univariate", 12.5, {"n_mc": 12})], "0123456789abcdef")
    rows = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if line.startswith("|") and len(cells) >= 2:
            rows[cells[0]] = cells[1:]
    assert rows["ch07_univariate"] == ["12.5", "{'n_mc': 12}"]
    assert rows["numpy"] == [np.__version__]
    # the BLAS numpy and scipy actually loaded (threadpoolctl reads the libraries in memory) is in the report
    loaded = {lib: info for info in threadpool_info() if info["user_api"] == "blas"
              for lib in ("numpy", "scipy") if f"{lib}.libs" in info["filepath"]}
    for lib in ("numpy", "scipy"):
        for what in ("BLAS", "LAPACK"):
            assert loaded[lib]["internal_api"] in rows[f"{lib} {what}"][0].lower()
            assert loaded[lib]["version"] in rows[f"{lib} {what}"][0]
        # and the kernels OpenBLAS chose for this CPU at run time (not only its build configuration)
        row = rows[f"BLAS loaded ({Path(loaded[lib]['filepath']).name})"][0]
        assert f"kernels {loaded[lib]['architecture']}" in row and loaded[lib]["version"] in row
    cpuinfo = Path("/proc/cpuinfo")
    models = [line.split(":", 1)[1].strip() for line in (cpuinfo.read_text().splitlines() if cpuinfo.is_file() else [])
              if line.startswith("model name")]
    assert rows["CPU"][0], "the report names no CPU"
    if models:  # /proc/cpuinfo names the model on x86 Linux; elsewhere only a non-empty row is checked
        assert rows["CPU"][0] == models[0]
    assert rows["numpy SIMD found"][0]
    threads = [f"{k}={os.environ.get(k, '1')}" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                                         "BLIS_NUM_THREADS")]
    assert rows["BLAS threads in every notebook's kernel"] == [", ".join(threads)]
