"""``bracing reproduce [--out DIR] [--quick] [--workers N]``: every experiment of the paper."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    from bracing.cli import EXIT_STATUS_HELP

    p = sub.add_parser(
        "reproduce", help="every experiment of the paper (Fig. 3-22) -> DIR/report.md",
        description="Run Fig. 3-22 of the paper on its 4-link arm and write the figures, "
                    "results.json and report.md (the table 'paper vs this run') into --out. "
                    "The folder appears only when everything is done; an interrupted run resumes "
                    "its sweep when started again with the same options. An existing --out is "
                    "replaced only when it is empty or an earlier reproduction (the files its "
                    "bracing-manifest.json lists, nothing else).",
        epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output folder (default: results)")
    p.add_argument("--quick", action="store_true",
                   help="reduced settings: fewer starts, a smaller sweep, shorter runs")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="processes (default: every core)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    from bracing.commands.simulate import add_engine_flag

    add_engine_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from bracing import outputs
    from bracing.errors import InvalidParameter
    from bracing.reproduce import ReproduceSettings, reproduce

    if args.workers is not None and args.workers < 1:
        raise InvalidParameter(f"--workers: must be >= 1, got {args.workers}")
    outputs.check_folder(args.out, outputs.REPRODUCTION, "--out")
    settings = (ReproduceSettings.quick_settings(args.workers, args.engine) if args.quick
                else ReproduceSettings.full(args.workers, args.engine))
    results = reproduce(args.out, settings, progress=not args.no_progress, flag="--out")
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
