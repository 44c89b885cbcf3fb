# SPDX-License-Identifier: BSD-3-Clause
r"""Offline analysis of a recording: the detector's batch engine over a bag, and what it found.

:func:`read_recording` reads the joint states of a rosbag2 bag (matched by joint name, in model
order) and, when the bag has them, the mock's ground truth: ``.../ground_truth/collision``
(std_msgs/Bool), ``.../ground_truth/collision_wrench`` and ``.../manipulation_wrench``
(geometry_msgs/WrenchStamped) and ``.../command_number`` (std_msgs/Int32), each aligned to the
joint states. :func:`run_engine` runs :meth:`DetectionPipeline.process
<nullspace_collision.core.detector.DetectionPipeline.process>` over it in chunks, the same code
and the same numbers as the live ``detector`` node (its debounce and latch state carried from
chunk to chunk). :func:`analyze` turns the result into

- detection *events*: runs of samples flagged as collisions (start, end, the peak of
  :math:`\|\tau_n\|` and the joint torque pattern :math:`\tau_n`, :math:`\tau_{ext}` there);
- with ground truth: each collision's detection delay (ms and samples, from the first sample
  of the collision force to the first flagged sample) and the force at detection, the missed
  collisions, and the *false alarms* (events that overlap no collision), with whether they fall
  in a manipulation phase;
- the largest :math:`\|\tau_n\|` over the collision-free samples (ground truth, or outside the
  detection events without it) and the threshold the paper's rule suggests there,
  :math:`1.2 \max \|\tau_n\|` (Okabe and Honda 2026, §4, via
  :func:`~nullspace_collision.calibration.calibration_from_norms`).

Alignment. The mock publishes its ground truth right after the joint states of the same
sample. Wrenches carry the sample's stamp and are matched by stamp; the Bool and Int32 topics
have no header and a joint state takes the first of their messages logged at or after its own
log time (in a live recording a message taken by the recorder out of order shifts that by one
sample).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .arrays import BoolArray, FloatArray, IntArray
from .core.compensation import VelocityEstimator
from .core.detector import PAPER_SAFETY_FACTOR, BatchResult, DetectionPipeline
from .core.isolation import difference_covariance
from .core.model import RobotModel
from .core.runs import true_runs
from .exceptions import BagFormatError, InvalidValue
from .findings import Analysis, CollisionOutcome, Event, ManipulationPhase
from .values import is_number

__all__ = [
    'PROCESS_CHUNK',
    'TRUTH_TOPICS',
    'Analysis',
    'CollisionOutcome',
    'Event',
    'GroundTruth',
    'ManipulationPhase',
    'Recording',
    'align_stamped',
    'align_unstamped',
    'analyze',
    'read_recording',
    'run_engine',
]


#: Samples per call of the batch engine: big enough to amortise numpy's call overhead,
#: small enough to keep a chunk's arrays in the CPU caches (measured best 4k to 16k).
PROCESS_CHUNK = 8192

#: Time constant of the causal velocity filter used when a bag has no velocities [s]
#: (the value ``calibrate`` uses).
VELOCITY_TIME_CONSTANT = 0.01

#: The mock's ground-truth topics (node ``mock_xarm`` in the root namespace) and their types.
#: A bag recorded with the mock in a namespace (``/xarm/mock_xarm/...``) is found by suffix.
TRUTH_TOPICS: Mapping[str, tuple[str, str]] = {
    'collision': ('/mock_xarm/ground_truth/collision', 'std_msgs/msg/Bool'),
    'collision_wrench': ('/mock_xarm/ground_truth/collision_wrench',
                         'geometry_msgs/msg/WrenchStamped'),
    'manipulation_wrench': ('/mock_xarm/ground_truth/manipulation_wrench',
                            'geometry_msgs/msg/WrenchStamped'),
    'command': ('/mock_xarm/command_number', 'std_msgs/msg/Int32'),
}

#: A ground-truth force above this counts as acting [N] (the mock reports exact zeros).
FORCE_EPSILON = 1e-6
#: The span of the differences whose covariance weighs the isolation's joints, when the
#: pipeline has no noise covariance: about a detection's rise time [s].
CONTACT_NOISE_LAG = 0.1

_CDR_LE = b'\x00\x01'


# -- reading -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class GroundTruth:
    """The mock's ground truth aligned to the joint states (None where the bag lacks a topic).

    Attributes:
        topics: key (``collision``, ``collision_wrench``, ``manipulation_wrench``,
            ``command``) to the topic read.
        collision: a collision force acts, (T,) bool.
        collision_wrench: collision wrench, base axes [N, N·m], (T, 6).
        manipulation_wrench: tool wrench at the TCP, base axes [N, N·m], (T, 6).
        command: the motion command number, (T,) int.
    """

    topics: Mapping[str, str] = field(default_factory=dict)
    collision: BoolArray | None = None
    collision_wrench: FloatArray | None = None
    manipulation_wrench: FloatArray | None = None
    command: IntArray | None = None

    @property
    def collision_force(self) -> FloatArray | None:
        """Magnitude of the collision force [N], (T,)."""
        if self.collision_wrench is None:
            return None
        return np.asarray(np.linalg.norm(self.collision_wrench[:, :3], axis=1))

    @property
    def manipulation_force(self) -> FloatArray | None:
        """Magnitude of the manipulation force [N], (T,)."""
        if self.manipulation_wrench is None:
            return None
        return np.asarray(np.linalg.norm(self.manipulation_wrench[:, :3], axis=1))

    @property
    def manipulation(self) -> BoolArray | None:
        """A manipulation force acts, (T,) bool."""
        force = self.manipulation_force
        return None if force is None else np.asarray(force > FORCE_EPSILON)

    @property
    def available(self) -> bool:
        """Whether the bag had the collision ground truth."""
        return self.collision is not None


@dataclass(frozen=True)
class Recording:
    """Joint states of a bag in model order, with the ground truth beside them.

    Attributes:
        path: the bag read.
        topic: the JointState topic.
        joint_names: column order of the arrays (the model's).
        stamp_ns: ``header.stamp`` [ns], (T,).
        log_time_ns: receive time [ns], (T,).
        q: positions [rad], (T, n).
        dq: velocities [rad/s], (T, n) (estimated when the bag has none).
        effort: motor currents [A] or torques [N·m] as recorded, (T, n).
        velocity_source: ``'bag'`` or ``'estimated'`` (causal filter on positions).
        truth: the ground truth (empty when the bag has none).
    """

    path: str
    topic: str
    joint_names: tuple[str, ...]
    stamp_ns: IntArray
    log_time_ns: IntArray
    q: FloatArray
    dq: FloatArray
    effort: FloatArray
    velocity_source: str
    truth: GroundTruth

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @property
    def t(self) -> FloatArray:
        """Time since the first sample [s], (T,)."""
        return np.asarray((self.stamp_ns - self.stamp_ns[0]) * 1e-9)

    @property
    def rate_hz(self) -> float:
        """Median sample rate [Hz]."""
        steps = np.diff(self.stamp_ns)
        steps = steps[steps > 0]
        return float(1e9 / np.median(steps)) if steps.size else 0.0

    @property
    def duration(self) -> float:
        """Time covered, first to last stamp plus one period [s]."""
        rate = self.rate_hz
        span = float((self.stamp_ns[-1] - self.stamp_ns[0]) * 1e-9)
        return span + (1.0 / rate if rate > 0 else 0.0)


def _find_topic(topics: Mapping[str, Any], key: str) -> str | None:
    name, msgtype = TRUTH_TOPICS[key]
    if name in topics and topics[name].msgtype == msgtype:
        return name
    suffix = name[len('/mock_xarm'):]
    found = [t for t, info in topics.items()
             if t.endswith(suffix) and info.msgtype == msgtype]
    return found[0] if len(found) == 1 else None


def _first_at_or_after(times: IntArray, at: IntArray) -> IntArray:
    """Return, per ``at``, the index of the first of ``times`` >= it (clipped to the last)."""
    index = np.searchsorted(times, at, side='left')
    return np.asarray(np.clip(index, 0, max(times.size - 1, 0)), dtype=np.int64)


def align_stamped(stamps: IntArray, truth_stamps: IntArray, values: Any) -> FloatArray:
    """Return, per sample, the value of the last message stamped at or before it.

    The rule for stamped ground truth (the wrenches carry their sample's stamp); a sample
    before the first message gets zeros.

    Args:
        stamps: the samples' ``header.stamp`` [ns], (T,).
        truth_stamps: the messages' ``header.stamp`` [ns], (N,), in any order.
        values: the messages' values, (N, k).

    Returns:
        (T, k) values.
    """
    data = np.asarray(values, dtype=np.float64)
    order = np.argsort(truth_stamps, kind='stable')
    index = np.searchsorted(np.asarray(truth_stamps)[order], stamps, side='right') - 1
    out = np.zeros((np.size(stamps), *data.shape[1:]))
    known = index >= 0
    out[known] = data[order][index[known]]
    return out


def align_unstamped(log_times: IntArray, truth_log_times: IntArray, values: Any) -> Any:
    """Return, per sample, the value of the first message logged at or after it.

    The rule for ground truth without a header (Bool, Int32): the mock publishes it right
    after the joint states of the same sample, so it is received (logged) after them.

    Args:
        log_times: the samples' receive (log) times [ns], (T,).
        truth_log_times: the messages' receive times [ns], (N,), sorted, N >= 1.
        values: the messages' values, (N,).

    Returns:
        (T,) values, of the type of ``values``.
    """
    return np.asarray(values)[_first_at_or_after(np.asarray(truth_log_times), log_times)]


def _wrench_stamped(bag: Any, topic: str) -> tuple[IntArray, FloatArray]:
    """Return ``header.stamp`` [ns] (N,) and the wrench (N, 6) of a WrenchStamped topic.

    Little-endian messages are sliced with numpy (the layout is fixed once the frame_id's
    length is); anything else goes through the bag reader's generic decoder.
    """
    from .bag.reader import read_topic_arrays

    times: list[int] = []
    payloads: list[bytes] = []
    for _, _, log_time, data in bag.raw_messages([topic]):
        times.append(log_time)
        payloads.append(data)
    order = np.argsort(np.array(times, dtype=np.int64), kind='stable')
    sizes = {len(p) for p in payloads}
    size = sizes.pop() if len(sizes) == 1 else 0
    if size >= 16 and all(p[:2] == _CDR_LE for p in payloads):
        rows = np.frombuffer(b''.join(payloads), dtype=np.uint8).reshape(-1, size)
        text = rows[:, 12:16].copy().view('<u4')[:, 0]
        start = 16 + int(text[0])
        start += -(start - 4) % 8  # doubles are 8-aligned after the encapsulation header
        if np.all(text == text[0]) and start + 48 == size:
            sec = rows[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64)
            nsec = rows[:, 8:12].copy().view('<u4')[:, 0].astype(np.int64)
            wrench = rows[:, start:].copy().view('<f8').astype(np.float64)
            stamps = sec * 1_000_000_000 + nsec
            return stamps[order], wrench[order]
    stamps_arr = read_topic_arrays(bag, topic, field='header.stamp').values
    wrench_arr = read_topic_arrays(bag, topic).values
    return (np.asarray(stamps_arr, dtype=np.int64),
            np.asarray(wrench_arr, dtype=np.float64).reshape(-1, 6))


def _read_truth(bag: Any, stamps: IntArray, log_times: IntArray,
                on_topic: Callable[[str, int], None] | None) -> GroundTruth:
    from .bag.reader import read_topic_arrays

    found = {key: _find_topic(bag.topics, key) for key in TRUTH_TOPICS}
    topics = {key: name for key, name in found.items() if name is not None}
    values: dict[str, Any] = {}
    for key, name in topics.items():
        if on_topic is not None:
            on_topic(name, int(bag.topics[name].count))
        if bag.topics[name].count == 0:
            continue
        if key.endswith('wrench'):
            truth_stamps, wrench = _wrench_stamped(bag, name)
            values[key] = align_stamped(stamps, truth_stamps, wrench)
        else:
            arrays = read_topic_arrays(bag, name)
            data = np.asarray(arrays.values)
            values[key] = align_unstamped(log_times, arrays.log_time_ns,
                                          data.astype(bool) if key == 'collision' else
                                          data.astype(np.int64))
    return GroundTruth(topics=topics, **values)


def read_recording(
    bag: str | Path,
    model: RobotModel,
    joint_names: Sequence[str] | None = None,
    *,
    topic: str | None = None,
    on_topic: Callable[[str, int], None] | None = None,
) -> Recording:
    """Read a bag's joint states (model order) and the mock's ground truth when present.

    Args:
        bag: the rosbag2 bag (directory or ``.mcap``).
        model: the robot model (joint order of the result).
        joint_names: the arm joints as named in the bag (default: the model's names).
        topic: the JointState topic (default: the bag reader's choice, see
            :func:`~nullspace_collision.bag.reader.read_joint_states`).
        on_topic: called with ``(topic, messages)`` before each topic is read (progress).

    Returns:
        The recording. Missing velocities are estimated with a causal filter
        (:class:`~nullspace_collision.core.compensation.VelocityEstimator`).

    Raises:
        BagFormatError: no usable JointState topic, fewer than two joint states, or joint
            states that lack positions or efforts for an arm joint.
    """
    from .bag.reader import JOINT_STATE, open_bag, read_joint_states

    names = tuple(model.joint_names if joint_names is None else joint_names)
    order = model.joint_index(names)
    with open_bag(bag) as handle:
        if on_topic is not None:
            if topic is not None and topic in handle.topics:
                on_topic(topic, int(handle.topics[topic].count))
            else:
                on_topic('joint states', max((int(i.count) for i in handle.topics.values()
                                              if i.msgtype == JOINT_STATE), default=0))
        arrays = read_joint_states(handle, topic, names)
        if len(arrays) < 2:
            raise BagFormatError(f'{bag}: {len(arrays)} joint state(s) on {arrays.topic}, '
                                 f'expected a recording (at least 2)')
        q = np.empty((len(arrays), model.n))
        dq = np.empty_like(q)
        effort = np.empty_like(q)
        q[:, order], dq[:, order], effort[:, order] = (arrays.position, arrays.velocity,
                                                       arrays.effort)
        for label, values in (('position', q), ('effort', effort)):
            if not np.all(np.isfinite(values)):
                bad = int(np.argmax(~np.all(np.isfinite(values), axis=1)))
                raise BagFormatError(f'{bag}: joint state {bad} on {arrays.topic} lacks '
                                     f'{label} values for an arm joint (or they are not '
                                     f'finite)')
        source = 'bag'
        if not np.all(np.isfinite(dq)):
            dq = VelocityEstimator(model.n, VELOCITY_TIME_CONSTANT).filter(arrays.stamp_ns, q)
            source = 'estimated'
        stamps = np.asarray(arrays.stamp_ns, dtype=np.int64)
        logs = np.asarray(arrays.log_time_ns, dtype=np.int64)
        truth = _read_truth(handle, stamps, logs, on_topic)
    return Recording(path=str(bag), topic=arrays.topic, joint_names=model.joint_names,
                     stamp_ns=stamps, log_time_ns=logs, q=q, dq=dq, effort=effort,
                     velocity_source=source, truth=truth)


# -- the batch engine --------------------------------------------------------------------------
def run_engine(pipeline: DetectionPipeline, recording: Recording, *,
               chunk: int = PROCESS_CHUNK,
               on_progress: Callable[[int, int], None] | None = None) -> BatchResult:
    """Run the detector's batch pipeline over a recording, continuing its decision state.

    The same as one :meth:`DetectionPipeline.process` call over the whole recording (and so as
    :meth:`~DetectionPipeline.step` per sample), in chunks of ``chunk`` samples.

    Args:
        pipeline: the detector pipeline (its state is used and updated; reset it first for a
            fresh start).
        recording: the joint states, model order.
        chunk: samples per call (> 0).
        on_progress: called with ``(done, total)`` after each chunk.

    Returns:
        The :class:`~nullspace_collision.core.detector.BatchResult` of every sample.

    Raises:
        InvalidValue: ``chunk`` < 1.
    """
    if not is_number(chunk, integer=True) or chunk < 1:
        raise InvalidValue('chunk', chunk, 'a number of samples >= 1')
    total = len(recording)
    parts: list[BatchResult] = []
    for start in range(0, total, int(chunk)):
        stop = min(start + int(chunk), total)
        parts.append(pipeline.process(recording.q[start:stop], recording.dq[start:stop],
                                      recording.effort[start:stop],
                                      recording.stamp_ns[start:stop]))
        if on_progress is not None:
            on_progress(stop, total)
    if len(parts) == 1:
        return parts[0]
    return BatchResult(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                          for f in fields(BatchResult)})


# -- findings ----------------------------------------------------------------------------------
def analyze(recording: Recording, result: BatchResult, *, debounce_samples: int = 1,
            factor: float = PAPER_SAFETY_FACTOR, threshold: float | None = None,
            pipeline: DetectionPipeline | None = None) -> Analysis:
    """Return the findings of the batch engine's ``result`` over ``recording``.

    Args:
        recording: the recording the result is of.
        result: :func:`run_engine`'s result (same length), or the live detector's outputs
            over the same samples; a gain that is not finite (not known) is left out of the
            suggested threshold's ``max_gain``.
        debounce_samples: the detector's debounce; a detection up to ``debounce - 1``
            samples after a collision's last sample still counts for it.
        factor: the paper's safety factor of the suggested threshold.
        threshold: the detector's configured threshold sigma; with it the suggested threshold
            is calibrated as the detector applies it (the statistic over the conditioning
            guard's ``result.threshold / sigma``, see :mod:`nullspace_collision.calibration`);
            without, on the statistic itself.
        pipeline: the pipeline the result came from: each event's contact is isolated with
            it (:meth:`DetectionPipeline.isolate`, at the event's peak, against the torque of
            the sample before the event); None: no isolation.

    Returns:
        The :class:`Analysis`.

    Raises:
        InvalidValue: the result does not match the recording.
    """
    total = len(recording)
    if len(result) != total:
        raise InvalidValue('result', f'{len(result)} samples',
                           f'the {total} samples of the recording')
    t = recording.t
    truth = recording.truth
    flagged = np.asarray(result.collision, dtype=bool)
    norm = np.asarray(result.norm, dtype=float)
    grace = max(int(debounce_samples) - 1, 0)
    truth_runs = true_runs(truth.collision) if truth.collision is not None else np.zeros(
        (0, 2), dtype=np.int64)
    near_collision = np.zeros(total, dtype=bool)
    for a, b in truth_runs:
        near_collision[a:min(b + grace, total)] = True
    events = _events(recording, result, flagged, near_collision, pipeline)
    outcomes = _outcomes(recording, truth_runs, flagged, norm, events, grace)
    free = _collision_free(recording, result, flagged, factor, threshold)
    top = int(np.argmax(norm))
    return Analysis(
        samples=total, duration_s=recording.duration, rate_hz=recording.rate_hz,
        joint_names=recording.joint_names, velocity_source=recording.velocity_source,
        max_norm=float(norm[top]), max_norm_s=float(t[top]), **free,
        events=tuple(events), collisions=tuple(outcomes),
        missed=tuple(i for i, o in enumerate(outcomes) if not o.detected),
        false_alarms=tuple(i for i, e in enumerate(events) if e.collision is False),
        degraded_samples=int(np.count_nonzero(result.degraded)),
        ground_truth=truth.collision is not None,
        manipulations=_manipulations(recording, flagged, norm))


def _events(recording: Recording, result: BatchResult, flagged: BoolArray,
            near_collision: BoolArray, pipeline: DetectionPipeline | None) -> list[Event]:
    """Return the runs of flagged samples as :class:`Event` (time order)."""
    t, truth, norm = recording.t, recording.truth, np.asarray(result.norm, dtype=float)
    command, manipulation = truth.command, truth.manipulation
    events = []
    noise = None
    if pipeline is not None and pipeline.contact_noise is None \
            and pipeline.projector.noise_covariance is None:
        lag = int(round(CONTACT_NOISE_LAG * recording.rate_hz))
        noise = difference_covariance(result.tau_ext, ~flagged & ~near_collision, lag)
    for a, b in true_runs(flagged):
        k = int(a + np.argmax(norm[a:b]))
        contact = None
        if pipeline is not None:
            before = result.tau_ext[a - 1] if a > 0 else None
            contact = pipeline.isolate(recording.q[k], result.tau_ext[k], before, noise)
        events.append(Event(
            start=int(a), stop=int(b), start_s=float(t[a]), end_s=float(t[b - 1]),
            peak_index=k, peak_s=float(t[k]), peak_norm=float(norm[k]),
            threshold=float(result.threshold[k]),
            tau_n=tuple(float(v) for v in result.tau_n[k]),
            tau_ext=tuple(float(v) for v in result.tau_ext[k]),
            command=None if command is None else int(command[k]),
            collision=None if truth.collision is None else bool(near_collision[a:b].any()),
            manipulation=None if manipulation is None else bool(manipulation[a:b].any()),
            channels=int(np.bitwise_or.reduce(result.channels[a:b])) if b > a else 0,
            contact=contact))
    return events


def _outcomes(recording: Recording, truth_runs: IntArray, flagged: BoolArray,
              norm: FloatArray, events: Sequence[Event], grace: int) -> list[CollisionOutcome]:
    """Return what the detector did about each ground-truth collision run."""
    t, truth, total = recording.t, recording.truth, len(recording)
    force, command = truth.collision_force, truth.command
    outcomes = []
    for a, b in truth_runs:
        hits = np.flatnonzero(flagged[a:min(b + grace, total)])
        first: int | None = int(a + hits[0]) if hits.size else None
        event = None
        if first is not None:
            event = next(i for i, e in enumerate(events) if e.start <= first < e.stop)
        outcomes.append(CollisionOutcome(
            start=int(a), stop=int(b), start_s=float(t[a]), end_s=float(t[b - 1]),
            peak_force=None if force is None else float(force[a:b].max()),
            peak_norm=float(norm[a:b].max()),
            command=None if command is None else int(command[a]),
            detected=first is not None, detection_index=first,
            delay_samples=None if first is None else first - int(a),
            delay_ms=None if first is None else float(
                (recording.stamp_ns[first] - recording.stamp_ns[a]) * 1e-6),
            force_at_detection=None if first is None or force is None else float(force[first]),
            event=event))
    return outcomes


def _collision_free(recording: Recording, result: BatchResult, flagged: BoolArray,
                    factor: float, threshold: float | None) -> dict[str, Any]:
    """Return the :class:`Analysis` fields of the collision-free samples (``free_*``...)."""
    from .calibration import calibration_from_norms

    t, truth, total = recording.t, recording.truth, len(recording)
    norm = np.asarray(result.norm, dtype=float)
    statistic = np.asarray(result.statistic, dtype=float)
    if threshold is not None:  # as the detector compares it with sigma
        statistic = statistic * (float(threshold) / np.asarray(result.threshold, dtype=float))
    if truth.collision is not None:
        free, basis = ~truth.collision, 'ground truth'
    else:
        free, basis = ~flagged, 'outside detection events'
    found: dict[str, Any] = {'free_basis': basis, 'free_samples': int(np.count_nonzero(free)),
                             'free_max_norm': None, 'free_max_s': None,
                             'free_max_command': None, 'suggested': None}
    if found['free_samples']:
        index = np.flatnonzero(free)
        k = int(index[np.argmax(norm[index])])
        gain = np.asarray(result.gain, dtype=float)[index]
        found.update(
            free_max_norm=float(norm[k]), free_max_s=float(t[k]),
            free_max_command=None if truth.command is None else int(truth.command[k]),
            suggested=calibration_from_norms(
                t[index], statistic[index], factor=factor,
                gain=gain if np.all(np.isfinite(gain)) else None,
                excluded=total - found['free_samples']))
    return found


def _manipulations(recording: Recording, flagged: BoolArray,
                   norm: FloatArray) -> tuple[ManipulationPhase, ...]:
    """Return the manipulation phases (tool force, no collision force) and the flags in them."""
    t, truth = recording.t, recording.truth
    force = truth.manipulation_force
    if force is None:
        return ()
    acting = force > FORCE_EPSILON
    if truth.collision is not None:
        acting &= ~truth.collision
    return tuple(ManipulationPhase(
        start=int(a), stop=int(b), start_s=float(t[a]), end_s=float(t[b - 1]),
        command=None if truth.command is None else int(truth.command[a]),
        peak_force=float(force[a:b].max()), peak_norm=float(norm[a:b].max()),
        flagged_samples=int(np.count_nonzero(flagged[a:b]))) for a, b in true_runs(acting))
