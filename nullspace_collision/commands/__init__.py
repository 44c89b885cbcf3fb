# SPDX-License-Identifier: BSD-3-Clause
"""Sub-commands of ``nullspace-collision``, one module each.

A module gives ``HELP`` (one line), ``DESCRIPTION``, ``add_arguments(parser)`` and
``command(args) -> int``, which holds the logic; :func:`nullspace_collision.cli.add_command`
makes the sub-command of it, and :mod:`nullspace_collision.cli` only dispatches. What is
known only when the parser is built may extend the description in ``add_arguments``
(``simulate`` lists the scenarios it finds).
"""
