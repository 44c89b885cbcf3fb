# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nodes/input_health.py: counts, sequence gaps, stamps, rate and staleness."""

from __future__ import annotations

import pytest

from nullspace_collision.nodes.input_health import WARN_HOLD, InputEvents, InputHealth


def seq(number: int) -> dict[str, int]:
    """Return an rmw message info with a publication sequence number."""
    return {'publication_sequence_number': number}


def test_events_stay_active_for_the_hold() -> None:
    """An event is active for hold seconds after its last occurrence, and counted."""
    events = InputEvents(hold=1.0)
    events.note('lost', 10.0, 'three lost', 3)
    events.note('repeated', 10.5, 'a repeat')
    assert events.active(10.9) == [('lost', 'three lost'), ('repeated', 'a repeat')]
    assert events.active(11.2) == [('repeated', 'a repeat')]
    assert events.active(11.6) == []
    assert (events.total('lost'), events.total('repeated'), events.total('x')) == (3, 1, 0)


def test_sequence_gaps_are_lost_messages() -> None:
    """Gaps in the sequence numbers count as lost messages, with a warning while recent."""
    health = InputHealth(started=0.0)
    for k, number in enumerate([1, 2, 5, 6, 9]):
        health.track_sequence(seq(number), 1.0 + 0.01 * k)
    assert health.events.total('lost') == 4
    (kind, text), = health.events.active(1.1)
    assert kind == 'lost' and text.startswith('4 joint_states messages lost')
    assert 'last gap 2' in text
    assert health.warnings(1.04 + WARN_HOLD + 0.01) == []


def test_missing_sequence_numbers_are_ignored() -> None:
    """Infos without a (positive integer) sequence number change nothing."""
    health = InputHealth(started=0.0)
    for info in (None, {}, seq(0), seq(-3), {'publication_sequence_number': None}, 'x'):
        health.track_sequence(info, 1.0)
    health.track_sequence(seq(7), 1.0)
    health.track_sequence(seq(8), 1.0)
    assert health.events.counts == {}


def test_interleaved_publishers() -> None:
    """Numbers going back twice within the hold are interleaved publishers, not losses."""
    health = InputHealth(started=0.0)
    health.publishers = 2
    for k, number in enumerate([100, 1, 101, 2, 102]):
        health.track_sequence(seq(number), 1.0 + 0.01 * k)
    assert health.events.total('lost') == 0
    assert health.events.total('interleaved') == 1
    (kind, text), = health.events.active(1.1)
    assert kind == 'interleaved' and 'went back 2 times' in text and '2 publishers' in text


def test_one_restart_is_not_interleaving() -> None:
    """A single jump back (a restarted publisher) warns of nothing."""
    health = InputHealth(started=0.0)
    for k, number in enumerate([50, 51, 1, 2, 3]):
        health.track_sequence(seq(number), 1.0 + 0.01 * k)
    assert health.events.counts == {}


def test_repeated_stamp_is_not_fresh() -> None:
    """A repeated stamp is warned about and does not refresh the age: a frozen driver."""
    health = InputHealth(started=0.0)
    assert health.note_stamp(1_000, 1.0) is False
    assert health.age(1.5) == pytest.approx(0.5)
    assert health.note_stamp(1_000, 1.5) is False
    assert health.age(2.0) == pytest.approx(1.0)
    assert health.events.total('repeated') == 1
    text = health.stale_text(2.0, timeout=0.2)
    assert text is not None and text.startswith('stale input: last new joint_states 1.000 s ago')
    assert 'repeat stamp 1000 ns (a frozen driver?)' in text


def test_stamp_going_back_is_reported_and_fresh() -> None:
    """A stamp that goes back is counted, processed (fresh), and asks for a velocity restart."""
    health = InputHealth(started=0.0)
    health.note_stamp(2_000_000_000, 1.0)
    assert health.note_stamp(1_500_000_000, 1.1) is True
    assert health.age(1.1) == 0.0
    (kind, text), = health.events.active(1.1)
    assert kind == 'backwards' and 'went back by 0.5 s' in text


def test_zero_stamp() -> None:
    """A zero stamp is warned about as unstamped, and is fresh."""
    health = InputHealth(started=0.0)
    assert health.note_stamp(0, 1.0) is False
    assert health.note_stamp(0, 1.1) is False
    assert health.events.total('unstamped') == 2 and health.events.total('repeated') == 0
    assert health.age(1.1) == 0.0


def test_staleness_before_any_message() -> None:
    """Before any sample the age runs from the start, and the text says none arrived."""
    health = InputHealth(started=5.0)
    assert not health.is_stale(5.1, timeout=0.2)
    assert health.stale_text(5.1, timeout=0.2) is None
    assert health.is_stale(5.3, timeout=0.2)
    assert health.stale_text(5.3, timeout=0.2) == (
        'stale input: no valid joint_states received in 0.30 s (stale_timeout 0.2 s)')


def test_rate() -> None:
    """The rate is valid messages per second between measurements; 0 Hz min_rate never warns."""
    health = InputHealth(started=0.0)
    assert health.rate is None and not health.rate_low(50.0)
    health.accept(30)
    health.measure_rate(1.0)
    assert health.rate == pytest.approx(30.0)
    assert health.rate_low(50.0) and not health.rate_low(0.0) and not health.rate_low(20.0)
    health.accept(100)
    health.measure_rate(2.0)
    assert health.rate == pytest.approx(100.0)


def test_accept_and_reject() -> None:
    """A refusal sets the error and its field; the next valid message clears them."""
    health = InputHealth(started=0.0)
    health.reject('joint_states.effort: nan is invalid', 'joint_states.effort')
    assert (health.invalid, health.error_field) == (1, 'joint_states.effort')
    assert health.error == 'joint_states.effort: nan is invalid'
    health.accept(2)
    assert (health.valid, health.error, health.error_field) == (2, None, '')
