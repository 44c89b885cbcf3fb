# SPDX-License-Identifier: BSD-3-Clause
"""The one command-line entry: ``nullspace-collision <command> ...``.

Errors of this package end the command with one readable line on stderr and exit code 2;
nothing a user can cause prints a traceback.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import importlib
import sys
from types import ModuleType
from typing import Any, NoReturn

from . import __version__
from .exceptions import NullspaceCollisionError

__all__ = ['COMMANDS', 'OneLineParser', 'add_command', 'build_parser', 'main']

#: Modules of :mod:`nullspace_collision.commands`, one per sub-command, in help order.
COMMANDS: tuple[str, ...] = (
    'paper_table',
    'simulate',
    'excitation',
    'identify',
    'calibrate',
    'analyze',
    'demo',
)


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr (exit code 2).

    The parser of this command line and of the ``record`` and ``replay`` nodes.
    """

    def error(self, message: str) -> NoReturn:
        """Print one line naming the problem and exit with code 2."""
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def add_command(subparsers: Any, module: ModuleType) -> argparse.ArgumentParser:
    """Add the sub-command of a :mod:`nullspace_collision.commands` module; return its parser.

    The command is the module's name with dashes (``paper_table`` -> ``paper-table``); the
    module gives its ``HELP`` and ``DESCRIPTION``, its options (``add_arguments(parser)``) and
    what runs it (``command(args) -> int``).
    """
    parser = subparsers.add_parser(module.__name__.rsplit('.', 1)[-1].replace('_', '-'),
                                   help=module.HELP, description=module.DESCRIPTION)
    module.add_arguments(parser)
    parser.set_defaults(func=module.command)
    return parser


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every sub-command registered."""
    parser = OneLineParser(
        prog='nullspace-collision',
        description='Sensorless collision detection robust to manipulation forces (xArm 6).',
    )
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name in COMMANDS:
        add_command(subparsers, importlib.import_module(f'{__package__}.commands.{name}'))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except NullspaceCollisionError as err:
        print(f'nullspace-collision {args.command}: error: {err}', file=sys.stderr)
        return 2
    except OSError as err:
        print(f'nullspace-collision {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
