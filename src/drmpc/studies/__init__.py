"""Studies: the comparison, Monte Carlo batches and benchmarks."""

from __future__ import annotations

from .bench import bench, format_bench, machine, naive_solve
from .compare import (
    DEFAULT_METHODS,
    METRICS,
    RUN_COLUMNS,
    TABLE_COLUMNS,
    CompareResult,
    aggregate,
    compare,
    parse_methods,
    print_progress,
    run_case,
    scaled_scenario,
    steps_within,
    table_markdown,
    write_outputs,
)
from .montecarlo import (
    FORMAT_VERSION,
    INPUT_TOL,
    STATE_TOL,
    BatchResult,
    batch_id,
    batch_progress,
    format_summary,
    read_seed_files,
    run_batch,
    run_seed,
    seed_file,
    summarize_batch,
    table_rows,
    write_table,
)

__all__ = ["BatchResult", "CompareResult", "DEFAULT_METHODS", "FORMAT_VERSION", "INPUT_TOL", "METRICS", "RUN_COLUMNS", "STATE_TOL", "TABLE_COLUMNS", "aggregate", "batch_id", "batch_progress", "bench", "compare", "format_bench", "format_summary", "machine", "naive_solve", "parse_methods", "print_progress", "read_seed_files", "run_batch", "run_case", "run_seed", "scaled_scenario", "seed_file", "steps_within", "summarize_batch", "table_markdown", "table_rows", "write_outputs", "write_table"]
