"""Same seed, same bits: the Chapter 7 runs do not depend on workers, chunking, order, or an interruption.

Every experiment the runner serves (univariate E1 and E6 of Table 7.1, a short-record
variant as in the sweep, where Standard QhatRhat fails, and the multivariate aerospace
example, whose ALS design is rank deficient) runs a few replicas with 1 and 2 workers, two
chunk sizes and two orders of experiments in one process; every stored array, failure
flag and failure message must be bit-identical. A run killed with SIGKILL in the middle
of a chunk must resume to the results of an uninterrupted run. The book build must not
depend on the user's matplotlib cache.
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

from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_experiment

ROOT = Path(__file__).resolve().parents[1]
SEED = [13, 7]
N_MC = 4
EXPERIMENTS = {
    "E1": lambda: univariate_experiment("E1"),
    "E6": lambda: univariate_experiment("E6"),
    "E1@N20": lambda: univariate_experiment("E1", n_id=20),  # too short for the ALS lags: failures
    "aerospace": aerospace_experiment,
}


def run(name, folder, workers=1, chunk=N_MC, n_mc=N_MC):
    return run_experiment(EXPERIMENTS[name](), n_mc, SEED, folder, n_workers=workers, chunk_size=chunk,
                          progress=False)


def assert_bit_identical(a, b, what):
    assert a.solutions == b.solutions, what
    assert sorted(a.arrays) == sorted(b.arrays), what
    for key in a.arrays:
        assert a.arrays[key].shape == b.arrays[key].shape, (what, key)
        assert a.arrays[key].tobytes() == b.arrays[key].tobytes(), (
            f"{what}: {key} differs by up to {np.nanmax(np.abs(a.arrays[key] - b.arrays[key]))}")
    assert a.failed.tobytes() == b.failed.tobytes(), (what, "failed")
    assert np.array_equal(a.messages, b.messages), (what, "messages")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One run per experiment, 1 worker, one chunk, in the order E1, E6, E1@N20, aerospace."""
    folder = tmp_path_factory.mktemp("reference")
    return {name: run(name, folder) for name in EXPERIMENTS}


def test_the_cases_cover_failures_and_the_rank_deficient_als(reference):
    assert reference["E1@N20"].failed.any(), "no failure among the replicas: the failure path is not covered"
    assert any(reference[n].failed.sum() < reference[n].failed.size for n in reference)
    q = reference["aerospace"].arrays["Q"]
    assert np.isfinite(q).any()  # the multivariate Standard QhatRhat (rank 4 of 7) produced estimates


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_worker_count_and_chunking_do_not_change_a_bit(reference, name, tmp_path):
    assert_bit_identical(reference[name], run(name, tmp_path / "c3", chunk=3), f"{name}: 1 worker, chunks of 3")
    assert_bit_identical(reference[name], run(name, tmp_path / "w2", workers=2, chunk=1),
                         f"{name}: 2 workers, chunks of 1")


def test_the_order_of_experiments_in_a_process_does_not_change_a_bit(reference, tmp_path):
    for name in reversed(list(EXPERIMENTS)):
        assert_bit_identical(reference[name], run(name, tmp_path, chunk=2), f"{name} after the others")


def test_a_run_killed_mid_chunk_resumes_to_the_uninterrupted_results(reference, tmp_path):
    n_mc, chunk = 6, 2
    script = textwrap.dedent(f"""
        from ddfilter_lite.comparison.experiments import aerospace_experiment
        from ddfilter_lite.comparison.montecarlo import run_experiment
        run_experiment(aerospace_experiment(), {n_mc}, {SEED}, {str(tmp_path)!r}, chunk_size={chunk}, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob("*/replicas_*.npz")):
            assert proc.poll() is None, "the run ended before its first chunk was seen"
            assert time.monotonic() < deadline, "no chunk stored within 120 s"
            time.sleep(0.02)
        assert proc.poll() is None, "the run finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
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
