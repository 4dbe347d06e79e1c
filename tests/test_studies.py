"""run_study: the same bits for any workers, chunking and order; failures kept; resume; interrupted chunks."""

import dataclasses

import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import univariate_experiment
from ddfilter_lite.comparison.open_questions import filtered_or_predicted_replica, partial_state_replica
from ddfilter_lite.comparison.studies import run_study

EXP = dataclasses.replace(univariate_experiment("E2"), n_vl=300)


def _same(a, b):
    assert sorted(a.arrays) == sorted(b.arrays)
    for k in a.arrays:
        np.testing.assert_array_equal(a.arrays[k], b.arrays[k], err_msg=k)
    np.testing.assert_array_equal(a.failed, b.failed)
    np.testing.assert_array_equal(a.messages, b.messages)


def test_workers_chunks_and_order_do_not_change_a_bit(tmp_path):
    kw = dict(args=(EXP,), progress=False)
    one = run_study("fp", filtered_or_predicted_replica, 6, [9, 1], tmp_path / "a", chunk_size=4, **kw)
    # another study first, in the same process, then the same one with other chunks and two workers
    run_study("other", filtered_or_predicted_replica, 2, [9, 2], tmp_path / "b", **kw)
    two = run_study("fp", filtered_or_predicted_replica, 6, [9, 1], tmp_path / "c", chunk_size=2, n_workers=2, **kw)
    _same(one, two)
    assert one.n == 6 and one.arrays["fit_filtered"].shape == (6, 1)


def test_a_failing_replica_is_counted_with_its_message(tmp_path):
    res = run_study("bad", partial_state_replica, 3, 1, tmp_path, args=(EXP, [1.0, 2.0]), progress=False)
    assert res.n_failed == 3 and res.failure_counts() == {"ValueError": 3}
    assert "c2 must have 1 entries" in res.messages[0]


def test_a_run_resumes_from_its_stored_chunks_and_a_half_chunk_is_redone(tmp_path, capsys):
    full = run_study("fp", filtered_or_predicted_replica, 4, 3, tmp_path, args=(EXP,), chunk_size=2)
    folder = next(tmp_path.iterdir())
    chunks = sorted(folder.glob("replicas_*.npz"))
    chunks[1].unlink()                                   # as if the run had been killed in its second chunk
    (folder / "replicas_000002_000004.tmp.npz").write_bytes(b"half-written")
    capsys.readouterr()
    again = run_study("fp", filtered_or_predicted_replica, 4, 3, tmp_path, args=(EXP,), chunk_size=2)
    assert "resuming, 2 of 4 replicas already stored" in capsys.readouterr().out
    _same(full, again)


def test_only_module_level_functions_are_accepted(tmp_path):
    with pytest.raises(TypeError, match="module-level function"):
        run_study("x", lambda rng: {}, 2, 1, tmp_path)
    with pytest.raises(ValueError, match="n_mc must be at least 1"):
        run_study("x", filtered_or_predicted_replica, 0, 1, tmp_path)
