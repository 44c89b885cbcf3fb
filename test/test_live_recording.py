# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.live_recording: live messages joined per sample by stamp."""

from __future__ import annotations

import random

import numpy as np
import pytest

from nullspace_collision.live_recording import LiveRecorder, live_inputs

ARM = tuple(f'joint{i}' for i in range(1, 7))
#: A driver's order, with a gripper joint the recorder ignores.
SENT = ('joint3', 'gripper', 'joint1', 'joint6', 'joint2', 'joint5', 'joint4')
STAMP0 = 1_700_000_000_000_000_000
PERIOD = 10_000_000


def sent(values: list[float]) -> list[float]:
    """Return per-ARM values in the SENT order (gripper 9.0)."""
    lookup = dict(zip(ARM, values, strict=True))
    return [lookup.get(n, 9.0) for n in SENT]


def messages(count: int, flagged: set[int], stale: set[int]) -> list[tuple]:
    """Return every message of ``count`` samples, in publication order, as recorder calls."""
    out: list[tuple] = []
    for k in range(count):
        stamp = STAMP0 + k * PERIOD
        q = [0.1 * k + j for j in range(6)]
        out.append(('add_joint_state', stamp, 1000 + 10 * k, SENT, sent(q), sent(q), sent(q)))
        out.append(('add_command', 1001 + 10 * k, 1 + k // 5))
        out.append(('add_wrench', 'collision_wrench', stamp, [float(k in flagged)] + [0.0] * 5))
        out.append(('add_wrench', 'manipulation_wrench', stamp, [0.0] * 6))
        if k in stale:
            out.append(('add_fail_safe',))
        out.append(('add_decision', stamp, k in flagged or k in stale, k in stale))
        out.append(('add_torque', 'tau_n', stamp, ARM, [float(k)] + [0.0] * 5))
        out.append(('add_torque', 'tau_ext', stamp, ARM, [2.0 * k] + [0.0] * 5))
    return out


def topic(call: tuple) -> str:
    """Return the topic a recorder call stands for (decisions and fail-safes share one)."""
    if call[0] in ('add_decision', 'add_fail_safe'):
        return 'collision_stamped'
    return f'{call[0]} {call[1]}' if isinstance(call[1], str) else call[0]


def feed(recorder: LiveRecorder, calls: list[tuple]) -> None:
    """Make the recorder calls."""
    for name, *args in calls:
        getattr(recorder, name)(*args)


def test_parts_arriving_in_any_order_are_joined_by_stamp() -> None:
    """Each sample gets its own decision, torques and truth, whatever the order across topics."""
    calls = messages(40, flagged={7, 8}, stale={20})
    by_topic: dict[str, list[tuple]] = {}
    for call in calls:  # one writer per topic keeps its order; topics interleave at random
        by_topic.setdefault(topic(call), []).append(call)
    rng = random.Random(3)
    mixed: list[tuple] = []
    queues = [list(q) for q in by_topic.values()]
    while any(queues):
        queue = rng.choice([q for q in queues if q])
        mixed.append(queue.pop(0))
    assert mixed != calls
    recorder = LiveRecorder(ARM)
    feed(recorder, mixed)
    samples = list(recorder.complete(final=True))
    assert [s.stamp_ns for s in samples] == [STAMP0 + k * PERIOD for k in range(40)]
    for k, s in enumerate(samples):
        assert s.q == tuple(0.1 * k + j for j in range(6))  # by name, gripper left out
        assert s.tau_n[0] == float(k) and s.tau_ext[0] == 2.0 * k
        assert s.collision_wrench[0] == float(k in (7, 8))
        assert s.decision == (k in (7, 8, 20)) and s.fail_safe == (k == 20)
        assert s.command == 1 + k // 5
    assert recorder.lost == 0


def test_fail_safe_messages_for_no_sample_are_counted_between_samples() -> None:
    """A fail-safe for no sample is never a sample; counted only between the two given."""
    recorder = LiveRecorder(ARM)
    calls = messages(10, flagged=set(), stale=set())
    k4 = calls.index(next(c for c in calls if c[0] == 'add_decision'
                          and c[1] == STAMP0 + 4 * PERIOD))
    calls[k4 + 1:k4 + 1] = [('add_fail_safe',)] * 3
    feed(recorder, [('add_fail_safe',)] + calls)  # one before the stream
    samples = list(recorder.complete(final=True))
    assert len(samples) == 10 and not any(s.decision for s in samples)
    first, last = samples[0].stamp_ns, samples[-1].stamp_ns
    assert recorder.fail_safe_between(first, last) == 3
    assert recorder.fail_safe_between(samples[5].stamp_ns, last) == 0


def test_a_sample_missing_a_part_waits_then_is_lost() -> None:
    """A sample without its decision blocks until a newer one is 2 s ahead, then is lost."""
    recorder = LiveRecorder(ARM)
    calls = [c for c in messages(3, set(), set())
             if not (c[0] == 'add_decision' and c[1] == STAMP0 + PERIOD)]
    feed(recorder, calls)
    assert [s.stamp_ns for s in recorder.complete()] == [STAMP0]
    late = messages(203, set(), set())[3 * 7:]  # samples 3..202, 2.01 s after sample 1
    feed(recorder, late)
    stamps = [s.stamp_ns for s in recorder.complete()]
    assert STAMP0 + PERIOD not in stamps and stamps[0] == STAMP0 + 2 * PERIOD
    assert recorder.lost == 1 and recorder.unmatched == [STAMP0 + PERIOD]


def test_live_inputs_leave_fail_safe_decisions_out_of_the_detections() -> None:
    """The result's collisions are the detections only; norms from tau_n, truth from force."""
    recorder = LiveRecorder(ARM)
    feed(recorder, messages(10, flagged={3, 4}, stale={8}))
    samples = list(recorder.complete(final=True))
    recording, result = live_inputs(samples, source='live', topic='/j', joint_names=ARM,
                                    threshold=2.0, truth_topics={'collision': '/w'})
    assert list(np.flatnonzero(result.collision)) == [3, 4]
    np.testing.assert_allclose(result.norm, np.arange(10.0))
    assert list(np.flatnonzero(recording.truth.collision)) == [3, 4]
    assert list(recording.truth.command) == [1] * 5 + [2] * 5
    assert recording.velocity_source == 'messages' and np.all(result.threshold == 2.0)
    assert recording.rate_hz == pytest.approx(100.0)
