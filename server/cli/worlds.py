"""`vantage worlds generate` (SPEC 2.6): procedural floor plans written as ROS maps."""

from __future__ import annotations

import argparse
from pathlib import Path

from server.cli.common import CliError, log

# The kind names without importing the generator (numpy, numba) at start-up; a test
# keeps them equal to server.worlds.generate.KIND_CHOICES.
KIND_CHOICES = ("office", "corridors", "hall", "curved", "clutter", "mixed")


def _generate(args: argparse.Namespace) -> None:
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if args.count < 1:
        raise CliError(f"--count must be >= 1, got {args.count}")
    if args.kind not in KIND_CHOICES:
        raise CliError(f"unknown --kind '{args.kind}'; the kinds are {', '.join(KIND_CHOICES)}")
    if args.out.exists() and not args.out.is_dir():
        raise CliError(f"--out {args.out} is a file, not a folder")
    from server.worlds.generate import generate_plan, write_plan

    for seed in range(args.seed, args.seed + args.count):
        plan = generate_plan(seed, args.kind)
        try:
            yaml_path = write_plan(plan, args.out)
        except OSError as exc:
            raise CliError(f"cannot write {plan.name} to {args.out}: {exc}") from exc
        log(f"{plan.name}: {plan.free_area_m2:.1f} m2 free, {len(plan.starts)} starts")
        print(yaml_path)
        print(yaml_path.with_suffix(".pgm"))


def add_worlds(commands) -> None:
    worlds = commands.add_parser("worlds", help="make worlds: procedural floor plans")
    actions = worlds.add_subparsers(dest="action", required=True)
    generate = actions.add_parser(
        "generate",
        help="write procedural floor plans as ROS maps (<kind>-<seed>.yaml + .pgm)",
        description="Write procedural floor plans as ROS map_server maps, "
        "OUT/<kind>-<seed>.yaml + .pgm, with their robot starts in the YAML.",
    )
    generate.add_argument("--seed", required=True, type=int, help="first seed, >= 0")
    generate.add_argument("--out", required=True, type=Path, help="output folder")
    generate.add_argument(
        "--kind",
        default="mixed",
        help=f"{', '.join(KIND_CHOICES)} (default: mixed, the kind drawn from the seed)",
    )
    generate.add_argument("--count", type=int, default=1, help="write seeds SEED..SEED+COUNT-1")
    generate.set_defaults(run=_generate)
