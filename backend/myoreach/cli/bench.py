"""``myoreach bench ...``: benchmarks that print measured figures (never asserted in tests)."""

from __future__ import annotations

import typer

bench_app = typer.Typer(
    help="Benchmarks: print throughput and latency figures.", no_args_is_help=True
)
