"""The ``sb3-lyapunov`` command line: ``sb3-lyapunov <command> ...``.

Each command is one entry of :data:`COMMANDS`: its help text, a function that adds its arguments
to an ``argparse`` parser, and a function that runs the parsed arguments and returns the exit
status. To add a command, write those two functions in its module and add one line here.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import NamedTuple

from sb3_lyapunov import plot


class Command(NamedTuple):
    """
    One sub-command of ``sb3-lyapunov``.

    :param help: One-line description.
    :param add_arguments: Adds the command's arguments to its parser.
    :param run: Runs the parsed arguments; returns the exit status.
    """

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


#: name -> command. Other commands (train, enjoy, ...) go here.
COMMANDS: dict[str, Command] = {
    "plot": Command("figures: learning curves and recovery rates", plot.add_arguments, plot.run),
}


def build_parser() -> argparse.ArgumentParser:
    """
    The parser of ``sb3-lyapunov`` with every command of :data:`COMMANDS`.

    :return: The parser.
    """
    parser = argparse.ArgumentParser(prog="sb3-lyapunov", description="Lyapunov-certified safe RL on Stable-Baselines3")
    commands = parser.add_subparsers(dest="command", required=True, metavar="{" + ",".join(COMMANDS) + "}")
    for name, command in COMMANDS.items():
        sub = commands.add_parser(name, help=command.help, description=command.help)
        command.add_arguments(sub)
        sub.set_defaults(_command=command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point of the ``sb3-lyapunov`` console script.

    :param argv: Arguments (default: ``sys.argv[1:]``).
    :return: Exit status.
    """
    args = build_parser().parse_args(argv)
    return int(args._command.run(args))


if __name__ == "__main__":
    sys.exit(main())
