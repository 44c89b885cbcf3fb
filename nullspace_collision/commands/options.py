# SPDX-License-Identifier: BSD-3-Clause
"""Options several commands share, declared once."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ['add_dynamics_options', 'add_fleet_options', 'add_params_option', 'add_topic_option',
           'dynamics_options']


def dynamics_options(args: argparse.Namespace) -> dict[str, Any]:
    """Return the parameter changes ``--dynamics`` and ``--observer-gain`` ask for.

    Empty when neither is given: the configuration's own values hold.
    """
    out: dict[str, Any] = {}
    if getattr(args, 'dynamics', None) is not None:
        out['dynamics'] = args.dynamics
    if getattr(args, 'observer_gain', None) is not None:
        out['observer_gain'] = args.observer_gain
    return out


def add_dynamics_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--dynamics`` and ``--observer-gain`` (the detector parameters of those names)."""
    parser.add_argument('--dynamics', choices=('static', 'momentum_observer'), default=None,
                        help="static (the paper's quasi-static torque) or momentum_observer "
                        '(the residual without inertial torques; for arms that move fast); '
                        "default: the configuration's")
    parser.add_argument('--observer-gain', type=float, metavar='K', default=None,
                        help="momentum observer gain [1/s] (default: the configuration's)")



def add_fleet_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--jobs``, ``--scheduler`` (exclusive) and ``--table``: a run over many bags."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--jobs', type=int, metavar='N', default=None,
                       help='over several bags: worker processes (default: every CPU; 1 runs '
                            'the bags one after the other in this process)')
    where.add_argument('--scheduler', metavar='ADDRESS', default=None,
                       help='over several bags: run them on the Dask cluster of this '
                            'scheduler (tcp://HOST:8786; workers need this package and the '
                            'bags at the same paths)')
    parser.add_argument('--table', metavar='OUT', default=None,
                        help='write the per-bag table to OUT.csv or OUT.json (by suffix; '
                             'Parquet needs pyarrow, not a dependency: convert the CSV)')


def add_topic_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--topic``: the JointState topic of the bags read."""
    parser.add_argument('--topic', metavar='T', help='JointState topic (default: the only one, '
                                                     "or the xArm's joint_states)")


def add_params_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--params``: identified parameters whose compensation the pipeline uses."""
    parser.add_argument('--params', metavar='FILE',
                        help='identified parameters (from identify): use their compensation')
