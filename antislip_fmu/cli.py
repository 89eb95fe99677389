"""The ``antislip`` command line: thin subcommands over the library.

Exit codes: 0 success, 1 a simulation or build failed, 2 bad input (scenario, parameter, path).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _cmd_build(args: argparse.Namespace) -> int:
    from .build import BuildError, build_all

    try:
        paths = build_all(dest_dir=args.output, source_dir=args.source)
    except BuildError as exc:
        print(f"antislip build: {exc}", file=sys.stderr)
        return EXIT_FAILED
    for path in paths:
        print(path)
    return EXIT_OK


def make_parser() -> argparse.ArgumentParser:
    """The argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="antislip", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"antislip-fmu {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    build = commands.add_parser("build", help="build AntiSlipPlant.fmu and AntiSlipController.fmu")
    build.add_argument("-o", "--output", type=Path, default=None, help="destination folder (default: fmus/)")
    build.add_argument("--source", type=Path, default=None, help="folder of the adapter scripts (default: fmus/)")
    build.set_defaults(handler=_cmd_build)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``antislip`` console script; returns the exit code."""
    args = make_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
