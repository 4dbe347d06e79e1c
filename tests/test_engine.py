"""The Monte-Carlo engine: verified storage, seeds in one normal form, reuse by replica index, checks at the door.

Every way a stored block can lie is made by hand on a small run, and the next run must name
the file in a warning, move it aside and recompute it to the clean run's arrays bit for bit:
a block swapped into another position, truncated, replaced by random bytes, with one bit
flipped, a short block in a longer slot, a block from another seed, another experiment, and
one computed under another OpenBLAS kernel (a real run in a subprocess with another
``OPENBLAS_CORETYPE``). A change of block size reuses every stored replica; bad arguments
fail before any work; two runs into one folder never compute a block twice; a SIGKILLed
two-worker run leaves no worker alive after 10 s.
"""

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_experiment
from ddfilter_lite.engine import (
    BlockError,
    StoredBlockWarning,
    numeric_environment,
    read_block,
    replica_seed,
    seed_entropy,
)

ROOT = Path(__file__).resolve().parents[1]
SOLS = ("Baseline", "Direct ARX")
SEED = [41, 3]


def small(name="E2"):
    return dataclasses.replace(univariate_experiment(name), n_id=200, n_vl=200)


def run(folder, n_mc=6, chunk=2, seed=SEED, name="E2", **kw):
    return run_experiment(small(name), n_mc, seed, folder, chunk_size=chunk, solutions=SOLS, progress=False, **kw)


def assert_same(a, b):
    assert a.solutions == b.solutions and sorted(a.arrays) == sorted(b.arrays)
    for k in a.arrays:
        assert a.arrays[k].tobytes() == b.arrays[k].tobytes(), k
    assert a.failed.tobytes() == b.failed.tobytes()
    assert np.array_equal(a.messages, b.messages)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return run(tmp_path_factory.mktemp("clean"))


def only_folder(results):
    (folder,) = [p for p in results.iterdir() if p.is_dir()]
    return folder


# -- seeds --------------------------------------------------------------------------------------------------------

def test_one_seed_has_one_normal_form_and_none_is_refused(tmp_path):
    assert seed_entropy(1) == seed_entropy(np.int64(1)) == seed_entropy([1]) == seed_entropy((1,)) == 1
    assert seed_entropy(np.array([4, 2])) == seed_entropy([4, 2]) == (4, 2)
    child = np.random.SeedSequence([4, 2]).spawn(8)[7]
    assert np.array_equal(replica_seed([4, 2], 7).generate_state(4), child.generate_state(4))
    for bad, kind in ((None, ValueError), (1.5, TypeError), ([1, [2]], TypeError), (True, TypeError),
                      ([], ValueError), (-1, ValueError)):
        with pytest.raises(kind, match="seed"):
            seed_entropy(bad)
    folders = set()
    for seed in (1, np.int64(1), [1], (1,)):
        run(tmp_path, n_mc=2, seed=seed)
        folders |= {p.name for p in tmp_path.iterdir()}
    assert len(folders) == 1, folders   # four spellings, one stored run
    with pytest.raises(ValueError, match="None"):
        run(tmp_path / "none", n_mc=2, seed=None)
    assert not (tmp_path / "none").exists()


# -- every kind of lying block is named, moved aside and recomputed bit for bit -------------------------------------

def _swap(folder):
    a, b = folder / "replicas_000000_000002.npz", folder / "replicas_000002_000004.npz"
    tmp = folder / "x"
    a.rename(tmp)
    b.rename(a)
    tmp.rename(b)
    return [a.name, b.name]


def _truncate(folder):
    p = folder / "replicas_000002_000004.npz"
    p.write_bytes(p.read_bytes()[:200])
    return [p.name]


def _random(folder):
    p = folder / "replicas_000004_000006.npz"
    p.write_bytes(np.random.default_rng(0).bytes(p.stat().st_size))
    return [p.name]


def _bit_flip(folder):
    p = folder / "replicas_000002_000004.npz"
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x10
    p.write_bytes(bytes(data))
    return [p.name]


@pytest.mark.parametrize("damage", [_swap, _truncate, _random, _bit_flip], ids=lambda f: f.__name__[1:])
def test_a_damaged_or_swapped_block_is_named_moved_aside_and_recomputed(tmp_path, clean, damage):
    run(tmp_path)
    folder = only_folder(tmp_path)
    names = damage(folder)
    with pytest.warns(StoredBlockWarning) as caught:
        again = run(tmp_path)
    warned = " ".join(str(w.message) for w in caught)
    assert all(name in warned for name in names), warned
    assert_same(clean, again)
    assert again.n_stored == 6 - 2 * len(names)
    assert len(list((folder / "rejected").iterdir())) == len(names)
    with _no_warning():
        assert_same(clean, run(tmp_path))   # repaired: the next run believes every block


class _no_warning:
    def __enter__(self):
        import warnings
        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("error", StoredBlockWarning)

    def __exit__(self, *exc):
        return self._ctx.__exit__(*exc)


def _foreign_block(src_results, dst_folder, name="replicas_000000_000002.npz"):
    src = only_folder(src_results) / name
    shutil.copy2(src, dst_folder / name)
    return name


@pytest.mark.parametrize("other", ["seed", "experiment"])
def test_a_block_of_another_seed_or_experiment_is_refused(tmp_path, clean, other):
    run(tmp_path / "mine")
    folder = only_folder(tmp_path / "mine")
    run(tmp_path / "other", n_mc=2, seed=[41, 4] if other == "seed" else SEED, name="E2" if other == "seed" else "E3")
    name = _foreign_block(tmp_path / "other", folder)
    with pytest.warns(StoredBlockWarning, match=rf"{name} from another {'seed' if other == 'seed' else 'run'}"):
        again = run(tmp_path / "mine")
    assert_same(clean, again)


def test_a_short_block_in_a_longer_slot_is_refused(tmp_path, clean):
    run(tmp_path / "short", n_mc=6, chunk=1)
    run(tmp_path / "mine", n_mc=6, chunk=2)
    folder = only_folder(tmp_path / "mine")
    (folder / "replicas_000000_000002.npz").unlink()
    shutil.copy2(only_folder(tmp_path / "short") / "replicas_000000_000001.npz", folder / "replicas_000000_000002.npz")
    with pytest.warns(StoredBlockWarning, match=r"replicas_000000_000002.npz holds replicas 0..0"):
        again = run(tmp_path / "mine")
    assert again.n == 6
    assert_same(clean, again)


def test_read_block_names_the_file_and_the_reason(tmp_path):
    run(tmp_path)
    path = only_folder(tmp_path) / "replicas_000000_000002.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(BlockError, match=r"replicas_000000_000002.npz: damaged, it cannot be read"):
        read_block(path, {})


_PRESCOTT_RUN = """
import dataclasses, sys
from ddfilter_lite.comparison.experiments import univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_experiment
spec = dataclasses.replace(univariate_experiment("E2"), n_id=200, n_vl=200)
run_experiment(spec, 2, [41, 3], sys.argv[1], chunk_size=2, solutions=("Baseline", "Direct ARX"), progress=False)
"""


_DIGEST = "from ddfilter_lite.engine.environment import environment_digest as d, numeric_environment as e; " \
          "print(d(), sorted(b['library'] for b in e()['blas']))"


@pytest.mark.parametrize("first", ["import cvxpy", "import scs", "import control"])
def test_the_numeric_environment_does_not_depend_on_what_was_imported_first(first):
    """cvxpy loads SCS's own OpenBLAS when it is imported. A process that imported it before its first
    numeric_environment() call (a test process after test_covariance's cvxpy checks) saw one more BLAS
    than its worker processes: another digest, so its workers' blocks were refused as computed elsewhere
    and computed again (found under OPENBLAS_CORETYPE=Haswell, one test file after another)."""
    plain = subprocess.run([sys.executable, "-c", _DIGEST], capture_output=True, text=True, check=True).stdout
    after = subprocess.run([sys.executable, "-c", f"{first}; {_DIGEST}"], capture_output=True, text=True,
                           check=True).stdout
    assert plain == after, (plain, after)


def test_a_block_of_another_openblas_kernel_is_refused_unless_asked(tmp_path, clean):
    kernels = {b["kernel"] for b in numeric_environment()["blas"]}
    other = "Haswell" if kernels & {"Katmai", "Prescott"} else "Prescott"
    env = {**os.environ, "OPENBLAS_CORETYPE": other}
    proc = subprocess.run([sys.executable, "-c", _PRESCOTT_RUN, str(tmp_path / "other")], env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    run(tmp_path / "mine")
    folder = only_folder(tmp_path / "mine")
    assert only_folder(tmp_path / "other").name != folder.name   # another kernel: another stored run
    name = _foreign_block(tmp_path / "other", folder)
    backup = folder / "rejected-copy.npz-keep"
    shutil.copy2(folder / name, backup)
    with pytest.warns(StoredBlockWarning, match=rf"{name} computed in another numeric environment"):
        again = run(tmp_path / "mine")
    assert_same(clean, again)
    # asked for, a block of the other kernel is believed (same code, seed and experiment)
    shutil.copy2(backup, folder / name)
    with _no_warning():
        mixed = run(tmp_path / "mine", mix_environments=True)
    assert mixed.n_stored == 6
    manifest = json.loads((folder / "manifest.json").read_text())
    assert len(manifest["environments_of_blocks"]) == 2


# -- storage by replica index --------------------------------------------------------------------------------------

def test_the_default_block_size_scales_with_the_run_and_its_workers(tmp_path, clean):
    """No chunk_size: at least four blocks per worker, at most MAX_BLOCK replicas each (issue 27 item 7)."""
    from ddfilter_lite.engine import MAX_BLOCK, default_block_size

    assert [default_block_size(n, w) for n, w in ((6, 1), (8, 2), (400, 1), (10_000, 2), (3, 16))] == [2, 1, 100, 100, 1]
    assert default_block_size(10**6, 1) == MAX_BLOCK
    res = run(tmp_path, n_mc=6, chunk=None)
    folder = only_folder(tmp_path)
    assert sorted(p.name for p in folder.glob("replicas_*.npz")) == [
        "replicas_000000_000002.npz", "replicas_000002_000004.npz", "replicas_000004_000006.npz"]
    assert_same(clean, res)   # the same replicas as any other block size


def test_a_block_size_change_reuses_every_stored_replica(tmp_path, clean):
    run(tmp_path, n_mc=6, chunk=2)
    folder = only_folder(tmp_path)
    before = sorted(p.name for p in folder.glob("replicas_*.npz"))
    again = run(tmp_path, n_mc=6, chunk=4)
    assert again.n_stored == 6 and sorted(p.name for p in folder.glob("replicas_*.npz")) == before
    assert_same(clean, again)
    more = run(tmp_path, n_mc=9, chunk=4)   # only replicas 6..8 are computed, on the grid of 4
    assert more.n_stored == 6
    assert sorted(p.name for p in folder.glob("replicas_*.npz")) == before + ["replicas_000006_000008.npz",
                                                                              "replicas_000008_000009.npz"]
    assert_same(clean, dataclasses.replace(more, arrays={k: v[:6] for k, v in more.arrays.items()},
                                           failed=more.failed[:6], messages=more.messages[:6]))
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["run"] == "E2" and manifest["seed"] == SEED and manifest["definition"]["n_id"] == 200
    assert [b["replicas"] for b in manifest["blocks"]] == [[0, 2], [2, 4], [4, 6], [6, 8], [8, 9]]
    assert "numpy" in manifest["environment_text"]


# -- arguments checked at the door --------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, kind, match", [
    (dict(experiment="E1"), TypeError, "experiment must be an Experiment"),
    (dict(solutions=("Foo",)), ValueError, "unknown solution 'Foo'"),
    (dict(solutions=()), ValueError, "at least one solution"),
    (dict(n_mc=2.7), ValueError, "n_mc must be a whole number"),
    (dict(n_mc=0), ValueError, "n_mc must be at least 1"),
    (dict(chunk_size=-2), ValueError, "chunk_size must be at least 1"),
    (dict(chunk_size=0), ValueError, "chunk_size must be at least 1"),
    (dict(chunk_size=1.5), ValueError, "chunk_size must be a whole number"),
    (dict(n_workers=0), ValueError, "n_workers must be at least 1"),
    (dict(seed=None), ValueError, "seed must be"),
    (dict(results_dir=None), TypeError, "results_dir must be the folder to store the run in"),
    (dict(results_dir=""), TypeError, "results_dir must be the folder"),
])
def test_bad_arguments_fail_before_any_work(tmp_path, kwargs, kind, match):
    args = dict(experiment=small(), n_mc=4, seed=1, results_dir=tmp_path / "r", chunk_size=2, solutions=SOLS,
                progress=False)
    args.update(kwargs)
    with pytest.raises(kind, match=match):
        run_experiment(**args)
    assert not (tmp_path / "r").exists()   # nothing stored, nothing computed


def test_a_string_is_one_solution(tmp_path):
    res = run_experiment(small(), 2, 1, tmp_path, solutions="Baseline", progress=False)
    assert res.solutions == ("Baseline",) and not res.failed.any()


# -- concurrent runs and clean endings -----------------------------------------------------------------------------

_RUN = """
import dataclasses, sys
from ddfilter_lite.comparison.experiments import univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_experiment
spec = dataclasses.replace(univariate_experiment("E2"), n_id=200, n_vl=200)
run_experiment(spec, int(sys.argv[2]), [41, 3], sys.argv[1], chunk_size=1, solutions=("Baseline", "Direct ARX"),
               progress=True, n_workers=int(sys.argv[3]))
"""


def test_two_runs_into_one_folder_never_compute_a_block_twice(tmp_path, clean):
    n_mc = 6
    procs = [subprocess.Popen([sys.executable, "-c", _RUN, str(tmp_path), str(n_mc), "1"], stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0]
    computed = [line for out in outs for line in out.splitlines() if "replicas, " in line]
    assert len(computed) == n_mc, outs   # every block computed once, by one of the two
    assert_same(clean, run(tmp_path))


def _children(pid):
    out = subprocess.run(["ps", "-eo", "pid=,ppid=,pgid=,args="], capture_output=True, text=True).stdout
    rows = [line.split(None, 3) for line in out.splitlines()]
    return {int(r[0]): r[3] if len(r) > 3 else "" for r in rows if len(r) >= 3 and int(r[1]) == pid}


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.is_file() and stat.read_text().split(") ")[-1].startswith("Z"))


def test_no_worker_outlives_a_sigkilled_two_worker_run_by_10_s(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _RUN, str(tmp_path), "400", "2"], stdout=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    workers = {}
    while time.monotonic() < deadline:
        workers = {p: a for p, a in _children(proc.pid).items() if "loky" in a}
        if len(workers) >= 2 and list(tmp_path.glob("*/replicas_*.npz")):
            break
        assert proc.poll() is None, "the run ended before its workers were seen"
        time.sleep(0.1)
    assert len(workers) >= 2, workers
    helpers = set(_children(proc.pid))
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed = time.monotonic()
    while time.monotonic() - killed < 10 and any(_alive(p) for p in helpers):
        time.sleep(0.2)
    alive = [p for p in helpers if _alive(p)]
    for p in alive:   # leave nothing behind, whatever the verdict
        os.kill(p, signal.SIGKILL)
    assert not alive, f"{len(alive)} of the run's processes outlived it by 10 s"


_CLAIMING = """
import sys
from pathlib import Path
from ddfilter_lite.engine.store import claim_lock, release_lock
folder = Path(sys.argv[1])
print("ready", flush=True)
i = 0
while True:   # claim and release locks until killed
    lock = folder / f"block_{i % 4}.lock"
    claim_lock(lock, what="a block")
    release_lock(lock)
    i += 1
"""


def test_a_process_killed_while_it_claims_a_lock_leaves_none_or_a_complete_one(tmp_path):
    """A lock is written whole before it appears: an empty lock (a kill between creating and writing it) was
    unreadable, so only its age could clear it, and a resumed run waited a minute (62 s seen in the
    kill-and-resume tests)."""
    import random
    import signal
    import subprocess
    import sys
    import time

    from ddfilter_lite.engine.store import claim_lock

    rng = random.Random(4)
    for trial in range(12):
        folder = tmp_path / f"t{trial}"
        folder.mkdir()
        with subprocess.Popen([sys.executable, "-c", _CLAIMING, str(folder)], stdout=subprocess.PIPE,
                              text=True) as proc:
            assert proc.stdout.readline().strip() == "ready"
            time.sleep(rng.uniform(0.005, 0.05))
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        for lock in folder.glob("*.lock"):
            record = json.loads(lock.read_text())   # complete: never empty or half written
            assert record["pid"] == proc.pid
            started = time.monotonic()
            assert claim_lock(lock) is None          # the dead holder's lock is taken over at once
            assert time.monotonic() - started < 1.0


def test_a_lock_held_by_an_exited_but_unreaped_process_is_taken_over(tmp_path):
    """A holder that has exited but whose parent has not waited for it yet (a zombie) still answers
    os.kill(pid, 0); its lock must count as stale, or a run that resumes before the reap waits forever."""
    import socket

    from ddfilter_lite.engine.store import claim_lock, release_lock

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        deadline = time.monotonic() + 30
        while Path(f"/proc/{proc.pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z":
            assert time.monotonic() < deadline, "the child never exited"
            time.sleep(0.05)
        os.kill(proc.pid, 0)   # no error: the zombie still has its pid
        lock = tmp_path / "block.lock"
        lock.write_text(json.dumps({"pid": proc.pid, "host": socket.gethostname(), "started": "then"}))
        started = time.monotonic()
        assert claim_lock(lock) is None
        assert time.monotonic() - started < 1.0 and json.loads(lock.read_text())["pid"] == os.getpid()
        release_lock(lock)
    finally:
        proc.wait()


# -- the local worker pool never waits for ever -----------------------------------------------------------------------

_RACE = """
import os, random, sys, time
import numpy as np
from ddfilter_lite.engine import backends
if sys.argv[1] != "shipped":
    backends.IDLE_TIMEOUT = float(sys.argv[1])
pause = float(sys.argv[2])
def norm(x):
    return float(np.linalg.norm(np.random.default_rng(x).normal(size=(100, 100))))
expected = sorted(norm(i) for i in range(4))
died = 0
for k in range(int(sys.argv[3])):
    try:
        assert sorted(backends.run_tasks(norm, [(i,) for i in range(4)], 2)) == expected
    except backends.WorkerDied as exc:
        died += 1
        print("WorkerDied:", exc, flush=True)
        backends.IDLE_TIMEOUT = None   # the next call starts a fresh pool, which must work
        assert sorted(backends.run_tasks(norm, [(i,) for i in range(4)], 2)) == expected
        print("the next call worked", flush=True)
        break
    time.sleep(pause + random.uniform(-0.05, 0.05))
print("calls that raised:", died, flush=True)
os._exit(0)   # a worker whose manager died waits 30 s for it at exit; each worker exits with this process
"""


def _race(idle_timeout, calls, pause=0.2):
    """Up to 40 two-worker runs under -W error (as this suite's filterwarnings), each started as the last one's
    workers reach the idle timeout: loky then warns in its manager thread, and the warning, an error here,
    kills that thread. Run in a subprocess so that a hang is a timeout, not a stopped suite."""
    return subprocess.run([sys.executable, "-W", "error", "-c", _RACE, str(idle_timeout), str(pause), str(calls)], capture_output=True,
                          text=True, timeout=240, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def test_a_pool_whose_manager_thread_died_raises_instead_of_waiting_for_ever():
    """The Prescott bare-machine run that stopped at 1455 of 1458 tests: a two-worker study waited for ever on a
    pool whose manager thread had died of loky's 'A worker stopped while some jobs were given' warning (an error
    under this suite's filterwarnings). With a short idle timeout that race happens within a few calls: each
    call must raise WorkerDied (within seconds), and the next call must work on a fresh pool."""
    out = _race(0.2, calls=40)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "calls that raised: 1" in out.stdout, "the race did not happen in 40 calls: this test no longer checks " \
                                                 "what it names"
    assert "manager thread stopped" in out.stdout and "the next call worked" in out.stdout, out.stdout[-2000:]


def test_the_shipped_pool_has_no_idle_timeout():
    """The pool the runs use is built with no idle timeout: no worker exits on its own, so the race above cannot
    start (the 15 calls this test once made could not have failed with the old 60 s timeout either)."""
    from ddfilter_lite.engine import backends

    assert backends.IDLE_TIMEOUT is None
    assert backends._executor(2)._timeout is None


def _blas_threads_after_loading_scipy():
    import scipy.linalg  # noqa: F401  (loaded in the worker after it started)
    from threadpoolctl import threadpool_info

    return [info["num_threads"] for info in threadpool_info()]


def test_every_local_worker_runs_one_blas_thread_even_in_a_library_it_loads_later():
    from ddfilter_lite.engine import run_tasks

    counts = list(run_tasks(_blas_threads_after_loading_scipy, [(), (), ()], n_workers=2))
    assert all(counts) and {n for row in counts for n in row} == {1}, counts
