# SPDX-License-Identifier: BSD-3-Clause
"""What the scenarios need to know about an arm, derived from its model (any URDF chain).

The links each joint moves, the links a force may act on, the wrist whose height the
joint-space motions keep above the base plane, and a bound on the reach that catches
millimetres written for metres.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..core.model import RobotModel

__all__ = ['link_names', 'moving_links', 'reach', 'wrist_frame']


def link_names(model: RobotModel) -> tuple[str, ...]:
    """Return the link each joint moves (its first body frame), in joint order."""
    mdl = model.model
    out = []
    for joint in range(1, mdl.njoints):
        bodies = [f.name for f in mdl.frames
                  if f.parentJoint == joint and f.type == pin.FrameType.BODY]
        out.append(bodies[0] if bodies else mdl.names[joint])
    return tuple(out)


def moving_links(model: RobotModel) -> tuple[str, ...]:
    """Return every link (body frame) a joint moves, in frame order."""
    return tuple(f.name for f in model.model.frames
                 if f.parentJoint > 0 and f.type == pin.FrameType.BODY)


def wrist_frame(model: RobotModel) -> str:
    """Return the link of the second-to-last joint (the wrist; ``link5`` on the xArm 6)."""
    links = link_names(model)
    return links[-2] if len(links) > 1 else links[-1]


def reach(model: RobotModel) -> float:
    """Return a bound on the TCP's distance from the base [m], rounded up to 0.1 m.

    The sum of the joint offsets along the chain, the tip frame's and the TCP's: no posture
    reaches farther (1.2 m for the xArm 6, whose real reach is 0.7 m).
    """
    mdl = model.model
    length = sum(float(np.linalg.norm(mdl.jointPlacements[j].translation))
                 for j in range(1, mdl.njoints))
    tip = mdl.frames[mdl.getFrameId(model.tip_frame)]
    length += float(np.linalg.norm(tip.placement.translation))
    length += float(np.linalg.norm(model.tcp_offset))
    return math.ceil(length * 10.0 - 1e-9) / 10.0
