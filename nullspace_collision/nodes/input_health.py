# SPDX-License-Identifier: BSD-3-Clause
"""The health of an input stream: counts, sequence gaps, odd stamps, rate and staleness.

Plain Python, no rclpy: the ``detector`` node feeds it what it sees (a message received, its
publisher's sequence number, its stamp, whether it was valid) with the time of a monotonic
clock, and its diagnostics read the verdict. Times are seconds of that clock; stamps are
integer nanoseconds.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ['WARN_HOLD', 'InputEvents', 'InputHealth']

#: A warning about the input (lost messages, odd stamps) stays up this long after the last
#: occurrence [s].
WARN_HOLD = 1.0


class InputEvents:
    """Anomalies of the input stream by kind: totals, and the last one's time and text.

    A kind is *active* (a warning is shown) for ``hold`` seconds after its last occurrence.

    Args:
        hold: how long a kind stays active after its last occurrence [s].
    """

    def __init__(self, hold: float = WARN_HOLD) -> None:
        self.hold = hold
        self.counts: dict[str, int] = {}
        self._last: dict[str, tuple[float, str]] = {}

    def note(self, kind: str, now: float, text: str, count: int = 1) -> None:
        """Record ``count`` occurrences of ``kind`` at ``now`` [s], described by ``text``."""
        self.counts[kind] = self.counts.get(kind, 0) + count
        self._last[kind] = (now, text)

    def active(self, now: float) -> list[tuple[str, str]]:
        """Return (kind, text) of the kinds seen within ``hold`` of ``now``, sorted by kind."""
        return sorted((kind, text) for kind, (when, text) in self._last.items()
                      if now - when <= self.hold)

    def total(self, kind: str) -> int:
        """Return how often ``kind`` occurred."""
        return self.counts.get(kind, 0)


class InputHealth:
    """What is known about the input stream: how much arrived, how fresh, how regular.

    Args:
        started: the time the watching started [s] (the age of a stream without messages).
        hold: how long an anomaly keeps its warning up [s].

    Attributes:
        events: the anomalies (``lost``, ``interleaved``, ``unstamped``, ``repeated``,
            ``backwards``).
        received: messages received.
        valid: messages processed.
        invalid: messages refused.
        internal_errors: unexpected failures while handling the input.
        lost_dds: messages the middleware reports lost.
        publishers: publishers of the input, as last counted.
        error: why the last message was refused, or None after a valid one.
        error_field: the field the refusal names (``internal`` for an internal error).
        rate: valid messages per second over the last measurement, or None before one.
        last_fresh: when the last new valid sample arrived, or None.
        last_repeat: when a sample last repeated the previous stamp, or None.
        last_stamp: the last stamp seen [ns], or None.
    """

    def __init__(self, started: float, hold: float = WARN_HOLD) -> None:
        self.started = started
        self.hold = hold
        self.events = InputEvents(hold)
        self.received = 0
        self.valid = 0
        self.invalid = 0
        self.internal_errors = 0
        self.lost_dds = 0
        self.publishers = 0
        self.error: str | None = None
        self.error_field = ''
        self.rate: float | None = None
        self.last_fresh: float | None = None
        self.last_repeat: float | None = None
        self.last_stamp: int | None = None
        self._last_sequence: int | None = None
        self._sequence_resets: list[float] = []
        self._rate_mark = (started, 0)

    # -- what arrived ----------------------------------------------------------------------
    def accept(self, count: int) -> None:
        """Record ``count`` valid messages processed; the input is no longer invalid."""
        self.error = None
        self.error_field = ''
        self.valid += count

    def reject(self, reason: str, field: str = '') -> None:
        """Record a refused message: ``reason`` names what is wrong, ``field`` where."""
        self.invalid += 1
        self.error = reason
        self.error_field = field

    def track_sequence(self, info: Mapping[str, Any] | Any, now: float) -> None:
        """Count gaps in the publisher's sequence numbers: messages that never reached us.

        Numbers that go back mean a new (restarted) publisher, or several publishers whose
        samples interleave (twice or more within ``hold``: a warning). Right after a jump
        back a jump forward is another publisher's numbering, not a loss.

        Args:
            info: the rmw message info (``publication_sequence_number``), or None.
            now: the time of arrival [s].
        """
        seq = info.get('publication_sequence_number') if isinstance(info, dict) else None
        if not isinstance(seq, int) or seq <= 0:
            return  # not reported by this RMW
        last, self._last_sequence = self._last_sequence, seq
        if last is None:
            return
        recent = [t for t in self._sequence_resets if now - t <= self.hold]
        self._sequence_resets = recent
        if seq <= last:
            recent.append(now)
            if len(recent) >= 2:
                self.events.note('interleaved', now, f'joint_states of several publishers '
                                 f'interleave (sequence numbers went back {len(recent)} times '
                                 f'within {self.hold:g} s; {self.publishers} publishers): '
                                 f'samples of different sources are mixed')
            return
        gap = seq - last - 1
        if gap > 0 and not recent:
            total = self.events.total('lost') + gap
            self.events.note('lost', now, f'{total} joint_states messages lost (gaps in the '
                             f'sequence numbers, last gap {gap}): input faster than the node '
                             f'takes it, or a lossy link', gap)

    def note_stamp(self, stamp: int, now: float) -> bool:
        """Note odd stamps and refresh the age for a new one; return whether it went back.

        A stamp that repeats the previous one is not a new sample (the age keeps growing:
        a frozen driver becomes stale); zero stamps and stamps that go back are warned
        about, and processed.
        """
        last = self.last_stamp
        self.last_stamp = stamp
        if stamp == 0:
            self.events.note('unstamped', now, 'joint_states unstamped (header.stamp 0): '
                             'repeats and reordering cannot be told')
        elif last is not None and stamp == last:
            self.last_repeat = now
            count = self.events.total('repeated') + 1
            self.events.note('repeated', now, f'joint_states repeat stamp {stamp} ns '
                             f'({count} repeats; a repeat is not a new sample)')
            return False
        elif last is not None and last != 0 and stamp < last:
            count = self.events.total('backwards') + 1
            self.events.note('backwards', now, f'joint_states stamp went back by '
                             f'{(last - stamp) * 1e-9:.6g} s ({count} times; processed, '
                             f'velocity estimate restarted)')
            self.last_fresh = now
            return True
        self.last_fresh = now
        return False

    # -- verdicts --------------------------------------------------------------------------
    def age(self, now: float) -> float:
        """Return the time since the last new valid sample (or since the start) [s]."""
        since = self.started if self.last_fresh is None else self.last_fresh
        return now - since

    def is_stale(self, now: float, timeout: float) -> bool:
        """Return whether no new valid sample arrived for longer than ``timeout`` [s]."""
        return self.age(now) > timeout

    def stale_text(self, now: float, timeout: float) -> str | None:
        """Return why the input is stale (for an ERROR), or None if it is not."""
        if not self.is_stale(now, timeout):
            return None
        if self.last_fresh is None:
            return (f'stale input: no valid joint_states received in {self.age(now):.2f} s '
                    f'(stale_timeout {timeout:g} s)')
        frozen = ''
        if self.last_repeat is not None and self.last_repeat > self.last_fresh:
            frozen = (f'; messages still arrive but repeat stamp {self.last_stamp} ns '
                      f'(a frozen driver?)')
        return (f'stale input: last new joint_states {self.age(now):.3f} s ago '
                f'(stale_timeout {timeout:g} s){frozen}')

    def measure_rate(self, now: float) -> None:
        """Update :attr:`rate` from the valid messages since the previous measurement."""
        mark_time, mark_count = self._rate_mark
        if now - mark_time > 0.0:
            self.rate = (self.valid - mark_count) / (now - mark_time)
        self._rate_mark = (now, self.valid)

    def rate_low(self, min_rate: float) -> bool:
        """Return whether the measured rate is below ``min_rate`` [Hz] (0: never)."""
        return min_rate > 0.0 and self.rate is not None and self.rate < min_rate

    def warnings(self, now: float) -> list[str]:
        """Return the texts of the anomalies still active at ``now``, sorted by kind."""
        return [text for _, text in self.events.active(now)]
