"""Evaluation against ground truth (DESIGN.md §4-§5): grid and trajectory metrics, the run
report, the benchmark summary. Reads the truth (``monoexplore.world``) after the fact; the
autonomy stack never imports this package (import-linter contract)."""

from monoexplore.eval.metrics import (
    EvaluationError,
    GridEvaluator,
    GridMetrics,
    MetricsConfig,
    ate_rmse_m,
    coverage_curve,
    explorable_cells,
    grid_metrics,
    path_length_m,
    scale_error,
    world_to_map_xyz,
)
from monoexplore.eval.report import (
    Outcome,
    ReportError,
    RunReport,
    load_report,
    summarize,
    summary_markdown,
    write_report,
    write_summary,
)

__all__ = [
    "EvaluationError",
    "GridEvaluator",
    "GridMetrics",
    "MetricsConfig",
    "Outcome",
    "ReportError",
    "RunReport",
    "ate_rmse_m",
    "coverage_curve",
    "explorable_cells",
    "grid_metrics",
    "load_report",
    "path_length_m",
    "scale_error",
    "summarize",
    "summary_markdown",
    "world_to_map_xyz",
    "write_report",
    "write_summary",
]
