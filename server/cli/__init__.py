"""The `vantage` command: thin argument parsing that delegates to the modules."""

from __future__ import annotations

import argparse
import sys

from server.cli.bench import add_bench
from server.cli.benchmark import add_benchmark
from server.cli.common import CliError
from server.cli.explore import add_evaluate, add_explore
from server.cli.export import add_export
from server.cli.serve import add_robot, add_serve
from server.cli.worlds import add_worlds


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line, as every other error of the command is."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="vantage", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    # The order of `vantage --help`.
    for add in (
        add_explore,
        add_bench,
        add_evaluate,
        add_export,
        add_benchmark,
        add_worlds,
        add_serve,
        add_robot,
    ):
        add(commands)
    return parser


def _glue_negative_points(argv: list[str]) -> list[str]:
    """`--start -2,0` as `--start=-2,0`: argparse would take the leading '-' for an option."""
    out: list[str] = []
    for arg in argv:
        if out and out[-1] == "--start" and arg.startswith("-") and "," in arg:
            out[-1] = f"--start={arg}"
        else:
            out.append(arg)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_glue_negative_points(argv))
    args.argv = argv
    try:
        args.run(args)
    except CliError as exc:
        print(f"vantage: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "vantage: interrupted; what was written is kept (a benchmark resumes where it "
            "stopped when run again)",
            file=sys.stderr,
        )
        return 130
    return 0
