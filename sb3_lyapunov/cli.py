"""The ``sb3-lyapunov`` console script: ``sb3-lyapunov plot {learning,recovery} ...`` (:mod:`sb3_lyapunov.plot`)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sb3_lyapunov import plot


def build_parser() -> argparse.ArgumentParser:
    """
    The parser of ``sb3-lyapunov``.

    :return: The parser, with the ``plot`` command.
    """
    parser = argparse.ArgumentParser(prog="sb3-lyapunov", description="Lyapunov-certified safe RL on Stable-Baselines3")
    commands = parser.add_subparsers(dest="command", required=True, metavar="{plot}")
    help_text = "figures: learning curves and recovery rates"
    plot.add_arguments(commands.add_parser("plot", help=help_text, description=help_text))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point of the ``sb3-lyapunov`` console script.

    :param argv: Arguments (default: ``sys.argv[1:]``).
    :return: Exit status.
    """
    return plot.run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
