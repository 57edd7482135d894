"""``bracing reproduce [--out DIR] [--quick] [--workers N]``: every experiment of the paper."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("reproduce", help="reproduce every experiment of the paper",
                       description="Run Fig. 3-22 of the paper on the default arm and write "
                                   "figures, results.json and report.md.")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--quick", action="store_true", help="reduced settings (about a minute)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: every core)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bracing.errors import InvalidParameter
    from bracing.experiments.reproduce import ReproduceSettings, reproduce

    if args.workers is not None and args.workers < 1:
        raise InvalidParameter(f"--workers: must be >= 1, got {args.workers}")
    settings = (ReproduceSettings.quick_settings(args.workers) if args.quick
                else ReproduceSettings.full(args.workers))
    results = reproduce(args.out, settings, progress=not args.no_progress)
    from bracing.report import comparison_rows

    print(f"{'quantity':58s} {'paper':>10s} {'ours':>10s} {'rel. diff':>9s}")
    for row in comparison_rows(results):
        ours = row.get("ours")
        rel = row.get("relative_difference")
        print(f"{row['quantity'][:58]:58s} {_fmt(row.get('paper')):>10s} {_fmt(ours):>10s} "
              f"{'' if rel is None else f'{100 * rel:+.0f} %':>9s}")
    print(f"report: {args.out}/report.md")
    return 0


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)
