"""The Monte-Carlo engine: seeds per replica, stored blocks verified before they are believed, workers.

Every Monte-Carlo run of the book goes through here: the Chapter 7 experiments
(:func:`~ddfilter_lite.comparison.montecarlo.run_experiment`), the studies beyond the thesis
(:func:`~ddfilter_lite.comparison.studies.run_study`) and the in-memory studies of Chapters 5
and 6 (:func:`~ddfilter_lite.comparison.montecarlo.run_replicas`) are thin adapters over it.

- :mod:`~ddfilter_lite.engine.seeds` -- one normal form per seed; replica ``i`` draws from child ``i``
- :mod:`~ddfilter_lite.engine.compiling` -- the compiled kernels' first use: cached on disk, announced with its time
- :mod:`~ddfilter_lite.engine.environment` -- the numeric environment (numpy, scipy, BLAS kernels) and the science sources
- :mod:`~ddfilter_lite.engine.blocks` -- a stored block: self-describing, checksummed, written atomically, verified
- :mod:`~ddfilter_lite.engine.store` -- a run's folder: verified blocks by replica index, manifest, block locks
- :mod:`~ddfilter_lite.engine.backends` -- this process, local workers that die with their parent, or Dask
- :mod:`~ddfilter_lite.engine.results` -- the one results type: arrays by replica, failures with type and message
- :mod:`~ddfilter_lite.engine.runner` -- the loop: missing replicas in blocks, stored, resumed, loaded verified
- :mod:`~ddfilter_lite.engine.export` -- a stored run as CSV (and Parquet) with its seed and definition; two runs compared
"""

from ddfilter_lite.engine.backends import WorkerDied, one_blas_thread, run_tasks, watch_parent  # noqa: F401
from ddfilter_lite.engine.blocks import (  # noqa: F401
    BLOCK_FORMAT,
    BLOCKS_PER_WORKER,
    MAX_BLOCK,
    Block,
    BlockError,
    array_checksum,
    block_name,
    default_block_size,
    parse_block_name,
    read_block,
    run_sizes,
    write_block,
)
from ddfilter_lite.engine.compiling import ENV_NOTICE, cache_location, compile_notice, compile_seconds, kernel_array  # noqa: F401
from ddfilter_lite.engine.environment import (  # noqa: F401
    NOT_IN_REPLICAS,
    describe_environment,
    environment_digest,
    hash_science_sources,
    numeric_environment,
    science_sources,
)
from ddfilter_lite.engine.export import (  # noqa: F401
    compare_runs,
    export_run,
    replica_rows,
    run_manifest,
    summary_table,
)
from ddfilter_lite.engine.results import Results, array_name  # noqa: F401
from ddfilter_lite.engine.runner import MESSAGE_LENGTH, load_run, map_replicas, run_fingerprint, run_stored  # noqa: F401
from ddfilter_lite.engine.seeds import replica_seed, seed_entropy  # noqa: F401
from ddfilter_lite.engine.store import (  # noqa: F401
    MANIFEST,
    RunStore,
    StoredBlockWarning,
    claim_lock,
    missing_ranges,
    release_lock,
)

__all__ = [
    "one_blas_thread", "run_tasks", "watch_parent", "WorkerDied",
    "BLOCK_FORMAT", "Block", "BlockError", "array_checksum", "block_name", "parse_block_name", "read_block",
    "write_block", "MAX_BLOCK", "BLOCKS_PER_WORKER", "default_block_size", "run_sizes",
    "ENV_NOTICE", "cache_location", "compile_notice", "compile_seconds", "kernel_array",
    "NOT_IN_REPLICAS", "describe_environment", "environment_digest", "hash_science_sources", "numeric_environment",
    "science_sources",
    "compare_runs", "export_run", "replica_rows", "run_manifest", "summary_table",
    "Results", "array_name",
    "MESSAGE_LENGTH", "load_run", "map_replicas", "run_fingerprint", "run_stored",
    "replica_seed", "seed_entropy",
    "MANIFEST", "RunStore", "StoredBlockWarning", "claim_lock", "missing_ranges", "release_lock",
]
