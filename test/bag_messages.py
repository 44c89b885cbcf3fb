# SPDX-License-Identifier: BSD-3-Clause
"""rosbags messages for the bag tests: the Jazzy typestore and JointStates built with it."""

from __future__ import annotations

from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

JS = 'sensor_msgs/msg/JointState'
TS = get_typestore(Stores.ROS2_JAZZY)
XARM = [f'joint{k}' for k in range(1, 7)]
T0 = 1_760_000_000_000_000_000  # [ns]
DT = 10_000_000  # 100 Hz [ns]


def js_message(stamp_ns: int, names: Any, position: Any = (), velocity: Any = (),
               effort: Any = (), frame_id: str = '') -> Any:
    """Return a rosbags JointState stamped ``stamp_ns`` [ns]."""
    header = TS.types['std_msgs/msg/Header'](
        stamp=TS.types['builtin_interfaces/msg/Time'](
            sec=int(stamp_ns) // 10**9, nanosec=int(stamp_ns) % 10**9),
        frame_id=frame_id,
    )
    return TS.types[JS](
        header=header, name=list(names), position=np.asarray(position, dtype=float),
        velocity=np.asarray(velocity, dtype=float), effort=np.asarray(effort, dtype=float),
    )
