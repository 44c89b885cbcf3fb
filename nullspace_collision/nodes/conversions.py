# SPDX-License-Identifier: BSD-3-Clause
"""sensor_msgs/JointState to arrays and back, by joint name; shared by all nodes.

Joints are matched by name, never by position: a message may list them in any order and
carry extra joints (a gripper), which are ignored. Arrays are in the order of the names the
reader or writer was built with (the robot model's joint order).

Plausibility. A finite value can still be garbage (a corrupted message, degrees sent as
radians, a driver fault reporting 1e9 A). :class:`InputBounds` holds what an arm can report
at all, from its URDF limits; a reader built with bounds refuses values beyond them:

- position: the URDF limits widened by :data:`POSITION_MARGIN` (0.5 rad) on each side;
- velocity: :data:`PLAUSIBILITY_FACTOR` (4) times the URDF velocity limit
  (xArm 6: 4 x 3.14 = 12.6 rad/s);
- effort: :data:`PLAUSIBILITY_FACTOR` times the URDF effort limit, in torque [N·m]
  (xArm 6: 200, 200, 128, 128, 128, 80 N·m) or, for motor currents, divided by the torque
  constant (xArm 6 with the nominal constants: 20 A on every joint).

The factor leaves room for peak currents and velocity noise above the rated values; a value
beyond it is not a measurement. A limit the URDF leaves at zero or infinite is not checked.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from dataclasses import dataclass
import struct

from builtin_interfaces.msg import Time
import numpy as np
from numpy.typing import ArrayLike, NDArray
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ..arrays import FloatArray
from ..bag.cdr import joint_state_layout
from ..exceptions import DimensionMismatch, InvalidValue, NullspaceCollisionError

__all__ = [
    'PLAUSIBILITY_FACTOR',
    'POSITION_MARGIN',
    'InputBounds',
    'InputHeader',
    'JointSample',
    'JointStateReader',
    'RawJointStateReader',
    'JointStateWriter',
    'joint_state',
    'ns_to_stamp',
    'stamp_to_ns',
]


#: Plausible |velocity| and |effort| as a multiple of the URDF's velocity and effort limits.
PLAUSIBILITY_FACTOR = 4.0
#: Plausible positions reach this far beyond the URDF's joint limits [rad].
POSITION_MARGIN = 0.5


#: ``header.stamp`` of a serialized message: sec (int32), nanosec (uint32) after the
#: 4-byte encapsulation header.
_STAMP = struct.Struct('<iI')


def stamp_to_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Return integer nanoseconds (>= 0) as a ``builtin_interfaces/Time``.

    Raises:
        InvalidValue: ``ns`` is negative or beyond the 32-bit seconds of the message.
    """
    value = int(ns)
    if value < 0 or value >= 2**31 * 1_000_000_000:
        raise InvalidValue('stamp', value, 'nanoseconds in [0, 2^31 s)')
    sec, nanosec = divmod(value, 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


@dataclass(frozen=True)
class JointSample:
    """The configured joints of one JointState, in the reader's order.

    Attributes:
        stamp_ns: ``header.stamp`` [ns].
        q: positions [rad], (n,).
        dq: velocities [rad/s], (n,), or None when the message has none.
        effort: efforts (motor current [A] or torque [N·m]), (n,), or None when absent.
    """

    stamp_ns: int
    q: FloatArray
    dq: FloatArray | None
    effort: FloatArray | None


def _limit(values: ArrayLike, n: int, field: str) -> FloatArray:
    arr = np.array(values, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise DimensionMismatch(field, f'({n},)', arr.shape)
    arr[~np.isfinite(arr) | (arr <= 0.0)] = np.inf  # not given: not checked
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class InputBounds:
    """The values an arm can report at all; beyond them a value is corrupt, not data.

    Build it with :meth:`from_limits`. Arrays are in the reader's joint order.

    Attributes:
        position_low: lowest plausible position [rad], (n,) (``-inf``: unchecked).
        position_high: highest plausible position [rad], (n,).
        velocity_max: largest plausible |velocity| [rad/s], (n,) (``inf``: unchecked).
        effort_max: largest plausible |effort| [A or N·m], (n,).
        effort_unit: ``'current'`` or ``'torque'``, for messages.
        factor: the multiple of the URDF limits the velocity and effort bounds are.
        margin: how far beyond the URDF position limits positions are plausible [rad].
    """

    position_low: FloatArray
    position_high: FloatArray
    velocity_max: FloatArray
    effort_max: FloatArray
    effort_unit: str = 'torque'
    factor: float = PLAUSIBILITY_FACTOR
    margin: float = POSITION_MARGIN

    @classmethod
    def from_limits(
        cls,
        lower: ArrayLike,
        upper: ArrayLike,
        velocity_limit: ArrayLike,
        effort_limit: ArrayLike,
        *,
        effort_unit: str = 'torque',
        torque_constants: ArrayLike | None = None,
        factor: float = PLAUSIBILITY_FACTOR,
        margin: float = POSITION_MARGIN,
    ) -> InputBounds:
        r"""Return the bounds for URDF limits (see the module docstring for the rule).

        .. math::

            q_{low} - m \le q \le q_{high} + m, \qquad |\dot q| \le k \dot q_{max},
            \qquad |i| \le k \tau_{max} / K_\tau \text{ (or } |\tau| \le k \tau_{max})

        Args:
            lower: position limits [rad], (n,).
            upper: position limits [rad], (n,).
            velocity_limit: URDF velocity limits [rad/s], (n,).
            effort_limit: URDF effort limits [N·m], (n,).
            effort_unit: ``'current'`` (efforts are motor currents [A]) or ``'torque'``.
            torque_constants: ``K_tau`` [N·m/A], (n,), needed for ``'current'``.
            factor: ``k`` >= 1 [-].
            margin: ``m`` >= 0 [rad].

        Returns:
            The bounds.

        Raises:
            InvalidValue: a bad ``effort_unit``, ``factor``, ``margin`` or torque constant.
            DimensionMismatch: the arrays do not all have n entries.
        """
        if not (np.isfinite(factor) and factor >= 1.0):
            raise InvalidValue('factor', factor, 'a finite number >= 1')
        if not (np.isfinite(margin) and margin >= 0.0):
            raise InvalidValue('margin', margin, 'a finite number >= 0 [rad]')
        if effort_unit not in ('current', 'torque'):
            raise InvalidValue('effort_unit', repr(effort_unit), "'current' or 'torque'")
        low = np.array(lower, dtype=float).reshape(-1)
        n = low.shape[0]
        high = np.array(upper, dtype=float).reshape(-1)
        if high.shape != (n,):
            raise DimensionMismatch('upper', f'({n},)', high.shape)
        low = np.where(np.isfinite(low), low - margin, -np.inf)
        high = np.where(np.isfinite(high), high + margin, np.inf)
        effort = _limit(effort_limit, n, 'effort_limit') * factor
        if effort_unit == 'current':
            if torque_constants is None:
                raise InvalidValue('torque_constants', 'missing',
                                   f'{n} torque constants [N·m/A] for motor currents')
            k = np.array(torque_constants, dtype=float).reshape(-1)
            if k.shape != (n,):
                raise DimensionMismatch('torque_constants', f'({n},)', k.shape)
            if not np.all(np.isfinite(k) & (k != 0.0)):
                raise InvalidValue('torque_constants', k.tolist(), 'non-zero numbers [N·m/A]')
            effort = effort / np.abs(k)
        for arr in (low, high, effort):
            arr.setflags(write=False)
        return cls(low, high, _limit(velocity_limit, n, 'velocity_limit') * factor, effort,
                   effort_unit, float(factor), float(margin))

    def check(self, field: str, values: FloatArray, names: Sequence[str]) -> None:
        """Raise if a value of ``field`` (``position``, ``velocity``, ``effort``) is implausible.

        Raises:
            InvalidValue: names the field, the joint, the value and the bound.
        """
        if field == 'position':
            bad = (values < self.position_low) | (values > self.position_high)
            if bad.any():
                j = int(np.argmax(bad))
                raise InvalidValue(
                    f'joint_states.{field}', f'{values[j]:.6g} at {names[j]}',
                    f'a plausible position in [{self.position_low[j]:.4g}, '
                    f'{self.position_high[j]:.4g}] rad (the URDF limits +- '
                    f'position_margin {self.margin:g} rad)')
            return
        bound = self.velocity_max if field == 'velocity' else self.effort_max
        bad = np.abs(values) > bound
        if bad.any():
            j = int(np.argmax(bad))
            if field == 'velocity':
                what = (f'|velocity| <= {bound[j]:.4g} rad/s (plausibility_factor '
                        f'{self.factor:g} x the URDF limit)')
            elif self.effort_unit == 'current':
                what = (f'|current| <= {bound[j]:.4g} A (plausibility_factor {self.factor:g} x '
                        f'the URDF effort limit / torque constant)')
            else:
                what = (f'|torque| <= {bound[j]:.4g} N·m (plausibility_factor {self.factor:g} '
                        f'x the URDF effort limit)')
            raise InvalidValue(f'joint_states.{field}', f'{values[j]:.6g} at {names[j]}',
                               f'a plausible value: {what}')


class JointStateReader:
    """Picks the configured joints out of JointState messages, by name.

    The name-to-index lookup is cached for the last ``name`` list seen, so a stream whose
    names do not change costs one list comparison per message.

    Args:
        joint_names: the joints to read, in the order the arrays will have.
        bounds: plausible values (in the same order); None checks finiteness only.

    Raises:
        InvalidValue: no names, or repeated names.
        DimensionMismatch: ``bounds`` are not for as many joints.
    """

    def __init__(self, joint_names: Sequence[str], bounds: InputBounds | None = None) -> None:
        names = tuple(joint_names)
        if not names or len(set(names)) != len(names):
            raise InvalidValue('joint_names', list(names), 'distinct joint names')
        if bounds is not None and bounds.position_low.shape != (len(names),):
            raise DimensionMismatch('bounds', f'({len(names)},)', bounds.position_low.shape)
        self.joint_names = names
        self.bounds = bounds
        self._cached_names: list[str] | None = None
        self._cached_index: NDArray[np.intp] = np.zeros(0, dtype=np.intp)

    def index(self, names: Sequence[str]) -> NDArray[np.intp]:
        """Return where each configured joint is in ``names`` (a message's ``name`` field).

        Raises:
            InvalidValue: a configured joint is missing from ``names`` or appears twice.
        """
        if self._cached_names is not None and names == self._cached_names:
            return self._cached_index
        lookup: dict[str, int] = {}
        for i, name in enumerate(names):
            if name in lookup and name in self.joint_names:
                raise InvalidValue('joint_states.name', list(names),
                                   f'each joint once ({name!r} appears twice)')
            lookup.setdefault(name, i)
        missing = [name for name in self.joint_names if name not in lookup]
        if missing:
            raise InvalidValue('joint_states.name', list(names),
                               f'names including {", ".join(self.joint_names)} '
                               f'(missing {", ".join(missing)})')
        index = np.array([lookup[name] for name in self.joint_names], dtype=np.intp)
        index.setflags(write=False)
        self._cached_names = list(names)
        self._cached_index = index
        return index

    def _field(self, msg: JointState, field: str, index: NDArray[np.intp],
               count: int) -> FloatArray | None:
        raw = getattr(msg, field)
        if len(raw) == 0:
            return None
        if len(raw) != count:
            raise DimensionMismatch(f'joint_states.{field}', f'({count},), one per name',
                                    (len(raw),))
        return self.check(field, np.asarray(raw, dtype=float)[index])

    def check(self, field: str, values: FloatArray) -> FloatArray:
        """Return ``values`` (configured joints' order) if finite and plausible, else raise.

        Raises:
            InvalidValue: a value is not finite or, with bounds, not plausible.
        """
        finite = np.isfinite(values)
        if not finite.all():
            bad = int(np.argmin(finite))
            raise InvalidValue(f'joint_states.{field}',
                               f'{values[bad]} at {self.joint_names[bad]}', 'finite numbers')
        if self.bounds is not None:
            self.bounds.check(field, values, self.joint_names)
        return values

    def read(self, msg: JointState, *, require_velocity: bool = False,
             require_effort: bool = True) -> JointSample:
        """Return the configured joints of ``msg``.

        Args:
            msg: the message.
            require_velocity: refuse a message without velocities.
            require_effort: refuse a message without efforts.

        Returns:
            The sample; ``dq``/``effort`` are None when absent and not required.

        Raises:
            InvalidValue: a joint is missing, a required field is empty, or a value of a
                configured joint is not finite or, with bounds, not plausible (the message
                says which).
            DimensionMismatch: a field's length differs from ``name``'s.
        """
        names = msg.name
        index = self.index(names)
        count = len(names)
        q = self._field(msg, 'position', index, count)
        if q is None:
            raise InvalidValue('joint_states.position', 'empty', 'one position per joint [rad]')
        dq = self._field(msg, 'velocity', index, count)
        if dq is None and require_velocity:
            raise InvalidValue('joint_states.velocity', 'empty',
                               'one velocity per joint [rad/s] (friction compensation needs '
                               'it)')
        effort = self._field(msg, 'effort', index, count)
        if effort is None and require_effort:
            raise InvalidValue('joint_states.effort', 'empty',
                               'one effort per joint (motor current [A] or torque [N·m])')
        return JointSample(stamp_to_ns(msg.header.stamp), q, dq, effort)


def _values(field: str, values: ArrayLike | None, n: int) -> array.array[float]:
    if values is None:
        return array.array('d')
    arr = np.ascontiguousarray(values, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise DimensionMismatch(field, f'({n},)', arr.shape)
    return array.array('d', arr.tobytes())


def joint_state(
    names: Sequence[str],
    *,
    stamp: Time | int | None = None,
    position: ArrayLike | None = None,
    velocity: ArrayLike | None = None,
    effort: ArrayLike | None = None,
    frame_id: str = '',
) -> JointState:
    """Return a JointState with the given joints (fields left empty when None).

    Args:
        names: joint names, (n,).
        stamp: ``header.stamp`` as a Time or integer nanoseconds (None: zero).
        position: [rad], (n,).
        velocity: [rad/s], (n,).
        effort: motor current [A] or torque [N·m], (n,).
        frame_id: ``header.frame_id``.

    Returns:
        The message.

    Raises:
        DimensionMismatch: a field does not have one value per name.
    """
    n = len(names)
    msg = JointState()
    msg.name = list(names)
    if isinstance(stamp, Time):
        msg.header.stamp = stamp
    elif stamp is not None:
        msg.header.stamp = ns_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.position = _values('position', position, n)
    msg.velocity = _values('velocity', velocity, n)
    msg.effort = _values('effort', effort, n)
    return msg


class JointStateWriter:
    """Fills one preallocated JointState with per-joint values in ``effort`` (or any field).

    For streams of torques published as JointState (``~/null_space_torque``): the names are
    set once, each :meth:`fill` sets the header and the values. The message is reused, so
    publish it before the next :meth:`fill`.

    Args:
        joint_names: the names, in the order of the values.
        field: the field that carries the values: ``effort``, ``position`` or ``velocity``.
    """

    def __init__(self, joint_names: Sequence[str], field: str = 'effort') -> None:
        if field not in ('effort', 'position', 'velocity'):
            raise InvalidValue('field', repr(field), "'effort', 'position' or 'velocity'")
        self.field = field
        self.msg = JointState()
        self.msg.name = list(joint_names)
        self._n = len(joint_names)

    def fill(self, stamp: Time, values: ArrayLike, frame_id: str = '') -> JointState:
        """Return the message with ``header`` = (``stamp``, ``frame_id``) and the values.

        Raises:
            DimensionMismatch: ``values`` is not (n,).
        """
        arr = np.ascontiguousarray(values, dtype=float)
        if arr.shape != (self._n,):
            raise DimensionMismatch(self.field, f'({self._n},)', arr.shape)
        msg = self.msg
        msg.header.stamp = stamp
        msg.header.frame_id = frame_id
        setattr(msg, self.field, array.array('d', arr.tobytes()))
        return msg


def _without_padding(data: bytes, floats: tuple[tuple[int, int], ...]) -> tuple[tuple[int, int],
                                                                                 ...]:
    """Return the byte ranges of a serialized JointState that fix its layout, padding left out.

    The encapsulation header, ``frame_id``, the names and the three array counts: the
    alignment padding between them (and before the doubles) is not set by rclpy's serializer,
    so equal layouts may differ there.
    """
    spans = [(0, 4)]
    pos = 12

    def align(to: int) -> None:
        nonlocal pos
        pos += -(pos - 4) % to

    def string() -> None:
        nonlocal pos
        align(4)
        size = int.from_bytes(data[pos:pos + 4], 'little')
        spans.append((pos, pos + 4 + size))
        pos += 4 + size

    string()  # frame_id
    align(4)
    count = int.from_bytes(data[pos:pos + 4], 'little')
    spans.append((pos, pos + 4))
    pos += 4
    for _ in range(count):
        string()
    for start, length in floats:
        align(4)
        spans.append((pos, pos + 4))  # the count
        pos = start + 8 * length
    return tuple(spans)


@dataclass(frozen=True)
class InputHeader:
    """The header of a serialized input, as the outputs need it (``stamp``, ``frame_id``)."""

    stamp: Time
    frame_id: str


_FIELDS = ('position', 'velocity', 'effort')


class RawJointStateReader:
    """Serialized JointStates to samples, with :class:`JointStateReader`'s checks.

    A message whose bytes outside the stamp and the float arrays equal those of the last one
    read in full (the same frame id, names and array lengths: a driver's stream) is decoded
    with numpy at the offsets :func:`~nullspace_collision.bag.cdr.joint_state_layout` found
    for it, and its values go through the same checks; any other message is deserialised by
    rclpy and read by :class:`JointStateReader`, so a bad message gets the same error either
    way. The configured joints of the three arrays are one slice of the bytes and pass one
    range test (the field's own check runs only to name a failure). A 6-joint JointState
    with the plausibility checks: 14 µs on the numpy path against 52 µs for rclpy's
    deserialisation and :meth:`JointStateReader.read` (median of 9 x 5,000 calls, one
    process, 2-core VM; one field at a time, the numpy path took 31 µs).

    Args:
        reader: the checks and the joints to read.
    """

    def __init__(self, reader: JointStateReader) -> None:
        self.reader = reader
        self._template = b''
        self._spans: tuple[tuple[int, int], ...] = ()
        self._index: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._fields: tuple[int, ...] = ()  # 0 position, 1 velocity, 2 effort: those present
        self._first = self._span = 0
        self._take: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._bounds_of: InputBounds | None = None
        self._range: tuple[FloatArray, FloatArray] = (np.zeros(0), np.zeros(0))
        self._frame_id = ''
        # Build rosbags' type store now (0.3 s), not on the first message.
        joint_state_layout(serialize_message(JointState()))

    def read(self, data: bytes | JointState) -> tuple[InputHeader | object, JointSample]:
        """Return the header and the sample of one message (serialized, or a JointState).

        Raises:
            InvalidValue, DimensionMismatch: as :meth:`JointStateReader.read` (efforts
                required).
        """
        if isinstance(data, JointState):
            return data.header, self.reader.read(data)
        if self._matches(data):
            return self._fast(data)
        try:
            msg = deserialize_message(data, JointState)
        except Exception as err:  # rclpy raises its C layer's errors for malformed bytes
            raise InvalidValue('joint_states', f'{len(data)} bytes rclpy cannot deserialize',
                               'a serialized sensor_msgs/JointState') from err
        sample = self.reader.read(msg)
        self._learn(data, msg)
        return msg.header, sample

    def _matches(self, data: bytes) -> bool:
        template = self._template
        if len(data) != len(template) or not template:
            return False
        return all(data[a:b] == template[a:b] for a, b in self._spans)

    def _fast(self, data: bytes) -> tuple[InputHeader, JointSample]:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        values = np.frombuffer(data, '<f8', self._span, self._first)[self._take]
        if self.reader.bounds is not self._bounds_of:
            self._range = self._ranges()
        low, high = self._range
        if not ((values >= low) & (values <= high)).all():
            self._raise_for(values)  # one test for all; the field checks name what failed
        n = self._index.size
        fields: list[FloatArray | None] = [None, None, None]
        for k, slot in enumerate(self._fields):
            fields[slot] = values[k * n:(k + 1) * n]
        stamp = Time(sec=sec, nanosec=nanosec)
        sample = JointSample(sec * 1_000_000_000 + nanosec, fields[0], fields[1], fields[2])
        return InputHeader(stamp, self._frame_id), sample

    def _raise_for(self, values: FloatArray) -> None:
        """Run the reader's checks field by field on values that failed the joint test."""
        n = self._index.size
        for k, slot in enumerate(self._fields):
            self.reader.check(_FIELDS[slot], values[k * n:(k + 1) * n])
        raise InvalidValue('joint_states', 'values outside the plausible range',
                           'finite, plausible values')  # not reached: a check raises

    def _ranges(self) -> tuple[FloatArray, FloatArray]:
        """Return the lowest and highest value that passes the reader's checks, per value.

        Finite everywhere (at most the largest float), so that infinities and NaN fail.
        """
        bounds = self.reader.bounds
        n = self._index.size
        big = np.finfo(float).max
        if bounds is None:
            per = [(np.full(n, -big), np.full(n, big))] * 3
        else:
            per = [(bounds.position_low, bounds.position_high),
                   (-bounds.velocity_max, bounds.velocity_max),
                   (-bounds.effort_max, bounds.effort_max)]
        low = np.concatenate([per[slot][0] for slot in self._fields])
        high = np.concatenate([per[slot][1] for slot in self._fields])
        self._bounds_of = bounds
        return np.maximum(low, -big), np.minimum(high, big)

    def _learn(self, data: bytes, msg: JointState) -> None:
        """Keep the layout of a message that was read in full (a fast path for its like)."""
        self._template = b''
        try:
            layout = joint_state_layout(data)
        except NullspaceCollisionError:
            return
        counts = [count for _, count in layout.floats] if layout is not None else []
        n = len(msg.name)
        if layout is None or counts[0] != n or counts[2] != n or counts[1] not in (0, n):
            return  # empty positions or efforts, odd lengths: the full read says why
        self._spans = _without_padding(data, layout.floats)
        self._index = self.reader.index(msg.name)
        present = [(slot, offset) for slot, (offset, count) in enumerate(layout.floats)
                   if count]
        self._fields = tuple(slot for slot, _ in present)
        # Every double lies at a multiple of 8 bytes from the first (CDR alignment), so one
        # frombuffer over the three arrays and one index take the configured joints of all.
        self._first = present[0][1]
        self._take = np.concatenate([(offset - self._first) // 8 + self._index
                                     for _, offset in present])
        self._span = int(self._take.max()) + 1
        self._range = self._ranges()
        self._frame_id = msg.header.frame_id
        self._template = bytes(data)

