"""The ``jaql`` command line: a thin dispatcher over learner, sim and server."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from learner.experiments.benches import all_benches


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand and bench."""
    parser = argparse.ArgumentParser(
        prog="jaql", description="JAQL Studio: teach a robot by demonstration and reinforcement."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    bench = commands.add_parser("bench", help="reproduce a figure or table of the dissertation")
    benches = bench.add_subparsers(dest="bench", required=True, metavar="NAME")
    for entry in all_benches():
        sub = benches.add_parser(entry.name, help=entry.help, description=entry.help)
        sub.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON")
        entry.add_arguments(sub)
        sub.set_defaults(run=entry.run)
    return parser


def write_json(path: Path, figures: dict) -> None:
    """Write figures to PATH, making its folder; a clear error if that is impossible."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(figures, indent=2) + "\n")
    except OSError as error:
        raise SystemExit(f"jaql: cannot write --json {str(path)!r}: {error.strerror}") from error


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``jaql`` console script."""
    args = build_parser().parse_args(argv)
    try:
        figures = args.run(args)
    except ValueError as error:
        print(f"jaql: {error}", file=sys.stderr)
        return 2
    if args.json is not None:
        write_json(args.json, figures)
        print(f"figures written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
