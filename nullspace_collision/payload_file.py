# SPDX-License-Identifier: BSD-3-Clause
"""The payload sidecar of the torque-constant step: which payload hung on the flange, when.

``identify --torque-constants`` compares static postures with and without a known payload;
this YAML file (version 1) says which time ranges of the recording carried which mass::

    format_version: 1
    frame: link_eef                     # the payload's CoM is given in this frame
    description: ...                    # optional, informative
    segments:
      - {start: 0.5, end: 2.5, mass: 0.0}               # [s after the first joint state], [kg]
      - {start: 3.0, end: 5.0, mass: 2.0, com: [0.05, 0.0, 0.06]}   # CoM [m]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
import yaml

from .arrays import FloatArray
from .compensation_file import _Dumper, _fail, _load, _mapping, _numbers, _required
from .exceptions import ConfigError
from .values import is_number

__all__ = ['PAYLOAD_FORMAT_VERSION', 'PayloadSegment', 'load_payloads', 'payload_arrays',
           'save_payloads']

#: Version of the payload sidecar format.
PAYLOAD_FORMAT_VERSION = 1


# -- payload sidecar ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PayloadSegment:
    """A time range of a torque-constant recording with a known payload on the flange.

    Attributes:
        start: start time, seconds after the bag's first joint state [s].
        end: end time [s], > start.
        mass: payload mass [kg] (0: no payload).
        com: payload centre of mass in ``frame`` [m], (3,).
        frame: the frame the payload hangs on.
    """

    start: float
    end: float
    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame: str = 'link_eef'


_PAYLOAD_KEYS = ('format_version', 'frame', 'segments', 'description')
_SEGMENT_KEYS = ('start', 'end', 'mass', 'com')


def _number(source: str, key: str, value: Any, low: float | None = None,
            unit: str = '') -> float:
    if not is_number(value) or not math.isfinite(value):
        raise _fail(source, key, value, f'a number [{unit}]' if unit else 'a number')
    if low is not None and value < low:
        raise _fail(source, key, value, f'a number >= {low:g} [{unit}]')
    return float(value)


def load_payloads(path: str | Path) -> tuple[PayloadSegment, ...]:
    """Read a payload sidecar: which payload hung on the flange when.

    The format (SI units; times in seconds after the bag's first joint state)::

        format_version: 1
        frame: link_eef
        segments:
          - {start: 1.0, end: 5.0, mass: 0.0}
          - {start: 7.0, end: 11.0, mass: 2.0, com: [0.06, 0.0, 0.05]}

    Args:
        path: the YAML file.

    Returns:
        The segments, in file order.

    Raises:
        ConfigError: a missing file, bad YAML, or a bad key or value (named in the message).
    """
    file = Path(path)
    source = str(file)
    data = _load(file, 'the payload file')
    top = _mapping(source, '', data, _PAYLOAD_KEYS)
    version = top.get('format_version')
    if not is_number(version) or version != PAYLOAD_FORMAT_VERSION:
        raise _fail(source, 'format_version', version, str(PAYLOAD_FORMAT_VERSION))
    frame = top.get('frame', 'link_eef')
    if not isinstance(frame, str) or not frame:
        raise _fail(source, 'frame', frame, 'a frame name')
    raw = _required(source, top, 'segments', 'segments')
    if not isinstance(raw, list) or not raw:
        raise _fail(source, 'segments', raw, 'a non-empty list of segments')
    out = []
    for k, item in enumerate(raw):
        key = f'segments[{k}]'
        seg = _mapping(source, key, item, _SEGMENT_KEYS)
        start = _number(source, f'{key}.start', _required(source, seg, 'start', f'{key}.start'),
                        0.0, 's')
        end = _number(source, f'{key}.end', _required(source, seg, 'end', f'{key}.end'), 0.0, 's')
        if end <= start:
            raise _fail(source, f'{key}.end', end, f'a time after start ({start:g} s)')
        mass = _number(source, f'{key}.mass', _required(source, seg, 'mass', f'{key}.mass'),
                       0.0, 'kg')
        com = _numbers(source, f'{key}.com', seg.get('com', [0.0, 0.0, 0.0]), 3, unit='m')
        out.append(PayloadSegment(start, end, mass, (float(com[0]), float(com[1]),
                                                     float(com[2])), frame))
    return tuple(out)


def save_payloads(path: str | Path, segments: Sequence[PayloadSegment],
                  description: str = '') -> Path:
    """Write a payload sidecar (see :func:`load_payloads`).

    Raises:
        ConfigError: no segments, or segments on different frames.
    """
    if not segments:
        raise ConfigError('segments: expected at least one payload segment')
    frames = {seg.frame for seg in segments}
    if len(frames) != 1:
        raise ConfigError(f'segments: frames {sorted(frames)}, expected one frame for all')
    data: dict[str, Any] = {'format_version': PAYLOAD_FORMAT_VERSION}
    if description:
        data['description'] = description
    data['frame'] = segments[0].frame
    data['segments'] = [{'start': float(s.start), 'end': float(s.end), 'mass': float(s.mass),
                         'com': [float(c) for c in s.com]} for s in segments]
    file = Path(path)
    body = yaml.dump(data, Dumper=_Dumper, sort_keys=False, width=99)
    file.write_text('# Payloads on the flange during a torque-constant recording '
                    '(nullspace_collision).\n' + body, encoding='utf-8')
    return file


def payload_arrays(segments: Sequence[PayloadSegment], t: ArrayLike) -> tuple[FloatArray,
                                                                               FloatArray]:
    """Return the payload mass (T,) [kg] and CoM (T, 3) [m] at times ``t`` [s after start].

    Samples outside every segment get a NaN mass (not used).

    Raises:
        ConfigError: two segments overlap.
    """
    times = np.asarray(t, dtype=float).reshape(-1)
    mass = np.full(times.shape, np.nan)
    com = np.zeros((times.size, 3))
    ordered = sorted(segments, key=lambda s: s.start)
    for a, b in zip(ordered, ordered[1:], strict=False):
        if b.start < a.end:
            raise ConfigError(f'segments: [{a.start:g}, {a.end:g}] s and [{b.start:g}, '
                              f'{b.end:g}] s overlap, expected disjoint time ranges')
    for seg in ordered:
        inside = (times >= seg.start) & (times <= seg.end)
        mass[inside] = seg.mass
        com[inside] = seg.com
    return mass, com
