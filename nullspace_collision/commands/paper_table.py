# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision paper-table``: the paper's Table 1 (planar 2-DOF study), recomputed.

Prints, for both inverse-kinematics branches, every load case of Okabe and Honda (2026) §3
with its counteracting joint torque, ``||tau_n||`` and the detection result, then the exact
undetectable force at the c3 point (the §5 blind spot) and which branch shows the paper's c3
observation. Every number is computed by :mod:`nullspace_collision.core.planar`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, TextIO

import numpy as np
from numpy.typing import ArrayLike

from ..core.planar import (
    BranchStudy,
    ForceApplication,
    PaperStudy,
    PlanarArm,
    paper_study,
)

__all__ = ['add_arguments', 'command', 'format_table', 'paper_table', 'study_to_dict']


def _vec(values: ArrayLike, digits: int | None = None) -> str:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if digits is None:
        return '[' + ', '.join(f'{x:g}' for x in arr) + ']'
    return '[' + ', '.join(f'{x:+.{digits}f}' for x in arr) + ']'


def _point(arm: PlanarArm, app: ForceApplication) -> str:
    if app.link == 2 and app.distance == arm.l2:
        return 'TCP'
    return f'link {app.link}, {app.distance:g} m'


def _verdict(detected: bool) -> str:
    return 'collision' if detected else 'no collision'


def _branch_label(elbow: str) -> str:
    return f"'{elbow}' (q2 {'> 0' if elbow == 'down' else '< 0'})"


def _branch_rows(study: PaperStudy, branch: BranchStudy) -> list[str]:
    arm = study.arm
    header = (f'  {"case":<11} {"force [N]":<19} {"applied at":<16} {"tau [N·m]":<24} '
              f'{"||tau_n|| [N·m]":<16} result')
    lines = [
        f'Branch {_branch_label(branch.elbow)}: q = {_vec(np.degrees(branch.q), 4)} deg',
        header,
    ]
    for res in branch.results:
        apps = res.case.applications
        force = ' + '.join(_vec(a.force) for a in apps)
        where = ' + '.join(_point(arm, a) for a in apps)
        lines.append(f'  {res.case.name:<11} {force:<19} {where:<16} {_vec(res.tau, 6):<24} '
                     f'{res.tau_n_norm:<16.3e} {_verdict(res.detected)}')
    spot = branch.blind_spot
    force = '[' + ', '.join(f'{x:.6f}'.rstrip('0').rstrip('.') for x in spot.application.force)
    force += ']'
    lines.append(
        f'  {"blind spot":<11} {force:<19} {_point(arm, spot.application):<16} '
        f'{_vec(spot.tau, 6):<24} {spot.tau_n_norm:<16.3e} {_verdict(spot.detected)} '
        f'({math.degrees(spot.angle_to_c3):.4f} deg from c3)'
    )
    return lines


def format_table(study: PaperStudy) -> str:
    """Return the human-readable Table 1 of ``study``, both branches and the c3 note."""
    arm = study.arm
    v = _vec(study.directions[:, 0])
    lines = [
        'Okabe and Honda (2026) §3, Table 1: planar 2-link arm, '
        f'l1 = {arm.l1:g} m, l2 = {arm.l2:g} m,',
        f'TCP held at r = {_vec(study.target)} m, limited task space v = {v} '
        f'(o = 2, m = {study.directions.shape[1]}, n = 2),',
        f'threshold sigma = {study.threshold:g} N·m.',
        'tau = J_c^T f counteracts a force f at a point with Jacobian J_c; '
        '"link 2, d m" is d from joint 2.',
        '',
    ]
    for branch in study.branches:
        lines.extend(_branch_rows(study, branch))
        lines.append('')
    shows = study.branch(study.c3_branch)
    c2, c3 = shows.result('c2'), shows.result('c3')
    spot = shows.blind_spot
    others = [b for b in study.branches if b.elbow != study.c3_branch]
    ratio = c2.tau_n_norm / c3.tau_n_norm if c3.tau_n_norm > 0.0 else math.inf
    lines += [
        f'c3 observation: branch {_branch_label(study.c3_branch)}.',
        f'  c3 = {_vec(c3.case.applications[0].force)} N is '
        f'{math.degrees(spot.angle_to_c3):.4f} deg from the exact blind-spot force '
        f'[1, {spot.application.force[1]:.6f}] N,',
        f'  so ||tau_n|| = {c3.tau_n_norm:.3e} N·m, {ratio:.0f} times smaller than for c2 '
        f'({c2.tau_n_norm:.3e} N·m),',
        '  although c2 and c3 differ only in fy.',
        f'  At sigma = {study.threshold:g} N·m, c3 as printed in the paper: '
        f'{_verdict(c3.detected)};',
        f'  the exact blind-spot force (||tau_n|| = {spot.tau_n_norm:.1e} N·m): '
        f'{_verdict(spot.detected)}.',
    ]
    for other in others:
        oc3 = other.result('c3')
        lines.append(
            f"  On branch '{other.elbow}' c3 is {math.degrees(other.blind_spot.angle_to_c3):.2f}"
            f' deg from the blind spot: ||tau_n|| = {oc3.tau_n_norm:.3e} N·m, '
            f'{_verdict(oc3.detected)}.'
        )
    return '\n'.join(lines)


def _application(arm: PlanarArm, app: ForceApplication) -> dict[str, Any]:
    return {
        'force': [float(x) for x in app.force],
        'link': app.link,
        'distance': float(app.distance),
        'at': _point(arm, app),
    }


def study_to_dict(study: PaperStudy) -> dict[str, Any]:
    """Return ``study`` as JSON-ready data (SI units; angles in rad and deg)."""
    arm = study.arm
    branches = []
    for branch in study.branches:
        spot = branch.blind_spot
        branches.append({
            'elbow': branch.elbow,
            'q': [float(x) for x in branch.q],
            'cases': [
                {
                    'name': res.case.name,
                    'collision': res.case.collision,
                    'applications': [_application(arm, a) for a in res.case.applications],
                    'tau': [float(x) for x in res.tau],
                    'tau_n': [float(x) for x in res.tau_n],
                    'tau_n_norm': res.tau_n_norm,
                    'detected': res.detected,
                }
                for res in branch.results
            ],
            'blind_spot': {
                **_application(arm, spot.application),
                'tau': [float(x) for x in spot.tau],
                'tau_n_norm': spot.tau_n_norm,
                'detected': spot.detected,
                'angle_to_c3': spot.angle_to_c3,
                'angle_to_c3_deg': math.degrees(spot.angle_to_c3),
            },
        })
    return {
        'source': 'Okabe and Honda (2026), section 3, Table 1',
        'units': {'length': 'm', 'angle': 'rad', 'force': 'N', 'torque': 'N m'},
        'arm': {'l1': float(arm.l1), 'l2': float(arm.l2)},
        'target': [float(x) for x in study.target],
        'directions': study.directions.tolist(),
        'threshold': study.threshold,
        'branches': branches,
        'c3_branch': study.c3_branch,
    }


def paper_table(*, as_json: bool = False, out: TextIO | None = None) -> int:
    """Compute the study and print it as a table or as JSON; return the exit code 0.

    Args:
        as_json: print JSON instead of the table.
        out: stream to print to (standard output when None).
    """
    stream = sys.stdout if out is None else out
    study = paper_study()
    if as_json:
        stream.write(json.dumps(study_to_dict(study), indent=2) + '\n')
    else:
        stream.write(format_table(study) + '\n')
    return 0


def command(args: argparse.Namespace) -> int:
    """Run ``paper-table`` from parsed arguments."""
    return paper_table(as_json=bool(args.json))


#: One line for ``nullspace-collision --help``.
HELP = "recompute the paper's Table 1 (planar 2-DOF study) on both elbow branches"

#: The text above the options in ``nullspace-collision paper-table --help``.
DESCRIPTION = """\
Recompute Okabe and Honda (2026) Table 1: the planar 2-link arm's joint torques, ||tau_n|| and
detection results for rf, c1, c2, c3 and rf + c1 on both inverse-kinematics branches, plus the
exact undetectable (blind-spot) force at the c3 point.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``paper-table`` options to its parser."""
    parser.add_argument('--json', action='store_true', help='print the same data as JSON')
