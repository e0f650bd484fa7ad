"""The seed options the multi-seed benches share, so held-out seeds are one flag (Smart 2002,
chapter 7: means and intervals over independent experiments)."""

from __future__ import annotations

import argparse


def add_seed_arguments(parser: argparse.ArgumentParser, seeds: int, example: str) -> None:
    """--seeds (how many independent experiments) and --first-seed (where they start).

    example: a use of --first-seed for this bench's help, e.g. "--first-seed 10 --seeds 10
    runs seeds 10-19, held out from the default run"."""
    parser.add_argument("--seeds", type=int, default=seeds, help="independent experiments")
    parser.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help=f"seed of the first experiment; the rest follow it ({example})",
    )


def seed_range(args: argparse.Namespace) -> range:
    """The seeds --seeds and --first-seed ask for; a ValueError names a bad one."""
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {args.first_seed}")
    return range(args.first_seed, args.first_seed + args.seeds)


def seeds_label(args: argparse.Namespace) -> str:
    """How a plot's title names the seeds: "5 seeds", or "seeds 10-19" when held out."""
    seeds = seed_range(args)
    if len(seeds) == 1:
        return "1 seed" if seeds.start == 0 else f"seed {seeds.start}"
    return f"{len(seeds)} seeds" if seeds.start == 0 else f"seeds {seeds[0]}-{seeds[-1]}"
