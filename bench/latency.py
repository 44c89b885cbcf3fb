# SPDX-License-Identifier: BSD-3-Clause
r"""Input-to-flag latency of the ``detector`` node against a bare relay, over real DDS.

The bench process publishes sensor_msgs/JointState (the simulated xArm 6's
``free_motion`` samples, currents in ``effort``) on ``joint_states`` at 100, 250 and 1000 Hz
from a precise timer loop, with a sequence number in ``header.frame_id``. Two real processes
subscribe to that same stream at the same time:

* the ``detector`` node (``python -m nullspace_collision.nodes.detector_node``, identified
  compensation), whose ``~/collision`` (std_msgs/Bool) the bench receives;
* ``bench/relay_node.py``, which republishes each message unchanged (same QoS, same
  executor): the transport floor.

Latency is the DDS reception time in the bench process (rmw ``received_timestamp``,
CLOCK_REALTIME) minus the publish time (``time.time_ns()`` just before ``publish``, same
process, same clock): the receiving executor's own delay is not counted. A Bool carries no
sequence number, so each ``~/collision`` is matched to its input through the
``~/null_space_torque`` (which carries the input's ``frame_id``) published right after it
(:func:`pair_flags`). Dropped = published sequence numbers whose output never came back.
Everything stays on loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in a ROS domain
of this run's own (a file lock shared with the tests). Writes ``bench/results/latency.json``.

Run: ``.venv/bin/python bench/latency.py`` (``--quick``: 3 s per rate).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import inspect
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

from benchinfo import print_table
from detection_quality import identified_config, load_average, save
import numpy as np

from nullspace_collision.detector_setup import write_ros_params
from nullspace_collision.supervisor import Child, DomainLease, ros_environment

NAME = 'latency'
HERE = Path(__file__).resolve().parent
RATES = (100.0, 250.0, 1000.0)
#: Target: detector p99 at most this times the relay's.
TARGET_RATIO = 1.5
#: Below this much time to the next publish the loop busy-waits instead of spinning [ns].
SPIN_MARGIN_NS = 250_000
#: Time given to late messages after each rate's stream [s].
DRAIN_S = 0.6
WARMUP_S = 2.0
DISCOVERY_TIMEOUT_S = 60.0
def write_parameters(path: Path, threshold: float) -> Path:
    """Write the detector's parameters file (identified compensation) to ``path``."""
    return write_ros_params(identified_config(threshold=threshold), path, node_name='/**')


def percentiles(values_us: np.ndarray) -> dict[str, float | None]:
    """Return p50, p99, max and mean [µs] (None when empty)."""
    if values_us.size == 0:
        return {'p50_us': None, 'p99_us': None, 'max_us': None, 'mean_us': None}
    p50, p99 = np.percentile(values_us, [50.0, 99.0])
    return {'p50_us': round(float(p50), 1), 'p99_us': round(float(p99), 1),
            'max_us': round(float(values_us.max()), 1),
            'mean_us': round(float(values_us.mean()), 1)}


class Bench:
    """The bench node: publisher, receivers and the timer loop (one thread, one executor)."""

    def __init__(self, context: Any, samples: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        self.node = Node('latency_bench', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=5000)
        self.publisher = self.node.create_publisher(JointState, 'joint_states', 10)
        self.relay: list[tuple[int, int]] = []
        self.flags: list[tuple[int, int, int]] = []
        self.torques: list[tuple[int, int, int, int]] = []
        self.diagnostics: dict[str, str] = {}
        # Callbacks that take (msg, info) get the rmw message info (rclpy >= Iron).
        self.subscriptions = [
            self.node.create_subscription(JointState, '/relay/joint_states', self._on_relay,
                                          deep),
            self.node.create_subscription(Bool, '/detector/collision', self._on_flag, deep),
            self.node.create_subscription(JointState, '/detector/null_space_torque',
                                          self._on_torque, deep),
        ]
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      10)
        self.msg = JointState()
        self.msg.name = [f'joint{i}' for i in range(1, 7)]
        self.q = samples.q.tolist()
        self.dq = samples.dq.tolist()
        self.effort = samples.effort.tolist()
        self.sent: dict[int, int] = {}
        self.seq = 0

    # -- receivers (DDS reception time, from the message info) -------------------------------
    def _on_relay(self, msg: Any, info: dict[str, Any]) -> None:
        self.relay.append((int(msg.header.frame_id), info['received_timestamp']))

    def _on_flag(self, msg: Any, info: dict[str, Any]) -> None:
        self.flags.append((info['publication_sequence_number'], info['source_timestamp'],
                           info['received_timestamp']))

    def _on_torque(self, msg: Any, info: dict[str, Any]) -> None:
        self.torques.append((int(msg.header.frame_id), info['publication_sequence_number'],
                             info['source_timestamp'], info['received_timestamp']))

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if 'detector' in status.name:
                self.diagnostics = {kv.key: kv.value for kv in status.values}
                self.diagnostics['level'] = str(int.from_bytes(status.level, 'little')
                                                if isinstance(status.level, bytes)
                                                else status.level)
                self.diagnostics['message'] = status.message

    # -- plumbing --------------------------------------------------------------------------
    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def wait_for_peers(self, timeout: float) -> None:
        """Wait until both nodes subscribe and publish (DDS discovery takes a second or two)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if (self.publisher.get_subscription_count() >= 2
                    and all(s.get_publisher_count() >= 1 for s in self.subscriptions)):
                return
            self.executor.spin_once(timeout_sec=0.1)
        raise RuntimeError(f'the detector and relay nodes did not appear within {timeout} s '
                           f'(subscribers {self.publisher.get_subscription_count()})')

    def publish(self) -> int:
        """Publish the next sample; return its sequence number."""
        k = self.seq % len(self.q)
        msg = self.msg
        msg.position = self.q[k]
        msg.velocity = self.dq[k]
        msg.effort = self.effort[k]
        seq = self.seq
        msg.header.frame_id = str(seq)
        wall = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(wall, 1_000_000_000)
        self.publisher.publish(msg)
        self.sent[seq] = wall
        self.seq += 1
        return seq

    def stream(self, rate_hz: float, duration: float) -> tuple[range, np.ndarray]:
        """Publish at ``rate_hz`` for ``duration`` [s] from a timer loop on absolute deadlines.

        Returns:
            The sequence numbers sent, and how late each publish was [µs].
        """
        period = round(1e9 / rate_hz)
        count = max(1, round(rate_hz * duration))
        clock = time.perf_counter_ns
        start = clock() + 20_000_000
        first = self.seq
        late = np.empty(count)
        for k in range(count):
            due = start + k * period
            while True:
                left = due - clock()
                if left <= 0:
                    break
                if left > SPIN_MARGIN_NS:
                    self.executor.spin_once(timeout_sec=(left - SPIN_MARGIN_NS) * 1e-9)
            late[k] = (clock() - due) / 1000.0
            self.publish()
        return range(first, self.seq), late

    # -- scoring ---------------------------------------------------------------------------
    def score(self, seqs: range) -> dict[str, Any]:
        """Return latency and drops of both paths for the sequence numbers ``seqs``.

        Relay: latency and drops by sequence number. Detector: drops are the inputs of the
        stream minus the ``~/collision`` messages published from its first input to its last
        answered one; latency is measured on the Bools :func:`pair_flags` can tie to their
        input (``latency_coverage`` says how many).
        """
        low, high = seqs.start, seqs.stop
        relay = {s: t for s, t in self.relay if low <= s < high}
        mapped, unmapped = pair_flags(self.flags, self.torques, self.sent)
        flag_of = {s: t for s, t in mapped.items() if low <= s < high}
        out: dict[str, Any] = {'published': len(seqs)}
        for label, got in (('relay', relay), ('detector', flag_of)):
            lat = np.array([(got[s] - self.sent[s]) / 1000.0 for s in seqs if s in got])
            out[label] = {**percentiles(lat), 'received': int(lat.size),
                          'dropped': len(seqs) - int(lat.size)}
        detector = out['detector']
        source_of = {received: src for _, src, received in self.flags}
        answered = [source_of[t] for t in flag_of.values()]
        first = self.sent[low]
        last = max(answered) if answered else first
        in_window = sum(1 for _, src, _ in self.flags if first <= src <= last)
        detector['latency_measured'] = detector.pop('received')
        detector['latency_coverage'] = round(detector['latency_measured'] / len(seqs), 4)
        detector['collision_received'] = in_window
        detector['dropped'] = max(0, len(seqs) - in_window)
        detector['null_space_torque_received'] = sum(
            1 for s, *_ in self.torques if low <= s < high)
        detector['flags_unmapped_total'] = unmapped
        return out


def pair_flags(flags: Sequence[tuple[int, int, int]],
               torques: Sequence[tuple[int, int, int, int]],
               sent: dict[int, int] | None = None) -> tuple[dict[int, int], int]:
    """Return the reception time of each input's ``~/collision`` Bool, by input sequence number.

    The detector publishes, per valid input, the Bool, the norm, ``~/null_space_torque``
    (which carries the input's number ``s`` in ``frame_id``) and ``~/external_torque``, in
    that order; fail-safe Bools come alone. With ``b`` and ``t`` the Bool's and the
    torque's publication sequence numbers, ``c = s - b`` is constant until a fail-safe Bool
    or a lost input changes it, and ``d = b - t`` until a fail-safe Bool does; a Bool
    directly followed (by source timestamp) by a torque gives both. A Bool between two such
    pairs that agree on ``c`` and ``d`` is input ``b + c``; where they disagree (a fail-safe
    Bool or a lost input in between, or a pair made wrong by lost messages), only the
    Bool's own torque, received right after it, can confirm which. With ``sent``, a Bool
    published before its input was is not that input's.

    Args:
        flags: ``(publication sequence number, source ns, reception ns)`` per Bool.
        torques: ``(input number, publication sequence number, source ns, reception ns)``
            per ``~/null_space_torque``.
        sent: input number -> publish time [ns] (the same clock as the source stamps).

    Returns:
        Input number -> Bool reception time [ns], and the number of Bools not mapped
        (fail-safe Bools, or Bools whose input cannot be told).
    """
    if not flags or not torques:
        return {}, len(flags)
    seq_of = {t: s for s, t, _, _ in torques}
    events = sorted([(src, 0, b) for b, src, _ in flags]
                    + [(src, 1, t) for _, t, src, _ in torques])
    candidates = [(events[k - 1][2], seq_of[events[k][2]] - events[k - 1][2],
                   events[k - 1][2] - events[k][2], events[k][0] - events[k - 1][0])
                  for k in range(1, len(events))
                  if events[k][1] == 1 and events[k - 1][1] == 0]
    if not candidates:
        return {}, len(flags)
    # A Bool's own torque follows it within a few publishes; a pair much further apart may
    # be a Bool whose torque was lost, then the next sample's torque (its Bool lost too).
    gap = float(np.median([g for *_, g in candidates]))
    pairs = sorted((b, c, d) for b, c, d, g in candidates if g <= 3.0 * gap)
    pair_b = np.array([b for b, _, _ in pairs])
    pair_c = np.array([c for _, c, _ in pairs])
    pair_d = np.array([d for _, _, d in pairs])
    torque_src = {s: src for s, _, src, _ in torques}
    flag_src = np.sort(np.array([src for _, src, _ in flags]))

    def confirmed(seq: int, src: int) -> bool:
        """Return whether input ``seq``'s torque came right after this Bool."""
        after = torque_src.get(seq)
        if after is None or after <= src:
            return False
        between = np.searchsorted(flag_src, after) - np.searchsorted(flag_src, src,
                                                                     side='right')
        return bool(between == 0)

    best: dict[int, tuple[int, int]] = {}
    unmapped = 0
    for b, src, received in flags:
        i = int(np.searchsorted(pair_b, b))
        seq = None
        if i < pair_b.size and pair_b[i] == b:
            seq = b + int(pair_c[i])
        elif (0 < i < pair_b.size and pair_c[i - 1] == pair_c[i]
              and pair_d[i - 1] == pair_d[i]):
            seq = b + int(pair_c[i])
        else:
            sides = {int(pair_c[k]) for k in (i - 1, i) if 0 <= k < pair_b.size}
            found = [b + c for c in sides if confirmed(b + c, src)]
            seq = found[0] if len(found) == 1 else None
        if seq is not None and sent is not None and not src > sent.get(seq, src):
            seq = None  # published before its input: a fail-safe Bool or a wrong offset
        if seq is None:
            unmapped += 1
            continue
        # Should a fail-safe Bool land on a sample, the sample's own Bool is the later one.
        if seq in best:
            unmapped += 1
            if best[seq][0] > src:
                continue
        best[seq] = (src, received)
    return {seq: received for seq, (_, received) in best.items()}, unmapped


def start_nodes(env: dict[str, str], params: Path, logs: Path) -> list[Child]:
    """Start the detector and the relay as real processes; return them."""
    commands = {
        'detector': [sys.executable, '-m', 'nullspace_collision.nodes.detector_node',
                     '--ros-args', '--params-file', str(params)],
        'relay': [sys.executable, str(HERE / 'relay_node.py')],
    }
    return [Child(name, command, env, logs / f'{name}.log') for name, command in commands.items()]


def measure(rates: Sequence[float], duration: float, threshold: float) -> dict[str, Any]:
    """Run both nodes and the stream at each rate; return the results."""
    import rclpy
    from rclpy.context import Context

    from nullspace_collision.sim import Simulator

    samples = Simulator('free_motion', seed=0).run()
    lease = DomainLease()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env = ros_environment(lease.domain_id)
    results: dict[str, Any] = {'domain_id': lease.domain_id, 'rates': {}}
    with tempfile.TemporaryDirectory(prefix='nullspace_latency_') as tmp:
        tmp_path = Path(tmp)
        params = write_parameters(tmp_path / 'detector.yaml', threshold)
        procs = start_nodes(env, params, tmp_path)
        context = Context()
        rclpy.init(context=context, domain_id=lease.domain_id)
        bench = None
        try:
            bench = Bench(context, samples)
            bench.wait_for_peers(DISCOVERY_TIMEOUT_S)
            warm, _ = bench.stream(100.0, WARMUP_S)
            bench.spin_for(DRAIN_S)
            for rate in rates:
                start = time.monotonic()
                load = load_average()
                seqs, late = bench.stream(rate, duration)
                bench.spin_for(DRAIN_S)
                bench.spin_for(1.1)  # one more diagnostics message
                scored = bench.score(seqs)
                scored['publish_lateness'] = percentiles(late)
                scored['load_average_before'] = load
                scored['detector_diagnostics'] = dict(bench.diagnostics)
                relay_p99 = scored['relay']['p99_us']
                det_p99 = scored['detector']['p99_us']
                scored['p99_ratio'] = (round(det_p99 / relay_p99, 3)
                                       if relay_p99 and det_p99 else None)
                results['rates'][f'{rate:g}'] = scored
                print(f'{rate:g} Hz: {len(seqs)} messages in {time.monotonic() - start:.1f} s; '
                      f"relay p99 {relay_p99} µs, detector p99 {det_p99} µs, dropped "
                      f"{scored['relay']['dropped']}/{scored['detector']['dropped']}",
                      flush=True)
            results['warmup_messages'] = len(warm)
        finally:
            if bench is not None:
                bench.node.destroy_node()
            context.try_shutdown()
            for proc in procs:
                results.setdefault('exit_codes', {})[proc.name] = proc.stop()
                results[f'{proc.name}_log_tail'] = proc.tail().splitlines()
            lease.release()
    return results


def profile_callback(samples: Any, count: int, threshold: float) -> dict[str, Any]:
    """Profile the detector node's ``joint_states`` callback in this process (cProfile).

    A :class:`~nullspace_collision.nodes.detector_node.DetectorNode` on a private context
    and domain gets ``count`` messages through its subscription's callback, one at a time
    (no backlog). Returns the callback's cost per message and the cumulative cost of its
    parts [µs]: reading the message, the pipeline step, and the four publishes.
    """
    import cProfile
    import pstats

    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState

    from nullspace_collision.config import build_pipeline
    from nullspace_collision.nodes.detector_node import DetectorNode

    lease = DomainLease()
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    try:
        config = identified_config(threshold=threshold)
        node = DetectorNode(config, build_pipeline(config), context=context)
        callback = node.subscription.callback
        with_info = len(inspect.signature(callback).parameters) >= 2
        stamp = time.time_ns()
        serial = 0

        def deliver(k: int) -> None:
            """Call the callback as the executor would, with a fresh message ``k``."""
            nonlocal serial
            serial += 1
            msg = JointState()
            msg.name = [f'joint{i}' for i in range(1, 7)]
            msg.position = samples.q[k % len(samples.q)].tolist()
            msg.velocity = samples.dq[k % len(samples.q)].tolist()
            msg.effort = samples.effort[k % len(samples.q)].tolist()
            msg.header.frame_id = str(serial)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                stamp + serial * 1_000_000, 1_000_000_000)
            if with_info:
                now = time.time_ns()
                callback(msg, {'publication_sequence_number': serial, 'source_timestamp': now,
                               'received_timestamp': now, 'reception_sequence_number': None})
            else:
                callback(msg)

        for k in range(200):
            deliver(k)
        clock = time.perf_counter_ns
        plain = np.empty(count)
        for k in range(count):
            start = clock()
            deliver(k)
            plain[k] = (clock() - start) / 1000.0
        profiler = cProfile.Profile()
        profiler.enable()
        for k in range(count):
            deliver(k)
        profiler.disable()
        stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
        parts = {'read (JointStateReader.read)': ('conversions.py', ('read',)),
                 'pipeline (DetectionPipeline.step/process)': ('core/detector.py',
                                                               ('step', 'process')),
                 'publish (rclpy Publisher.publish)': ('rclpy/publisher.py', ('publish',))}
        cumulative = {}
        for label, (file, names) in parts.items():
            total = sum(v[3] for k, v in stats.items()
                        if k[0].endswith(file) and k[2] in names)
            cumulative[label] = round(total / count * 1e6, 1)
        cumulative['everything (profiled, incl. building the message)'] = round(
            sum(v[2] for v in stats.values()) / count * 1e6, 1)
        errors = node.counts if hasattr(node, 'counts') else {}
        top = sorted(stats.items(), key=lambda item: item[1][2], reverse=True)[:12]
        node.destroy_node()
    finally:
        context.try_shutdown()
        lease.release()
    return {
        'messages': count,
        'callback_unprofiled': percentiles(plain),
        'cumulative_us_per_message': cumulative,
        'node_counts': dict(errors),
        'top_self_time_us_per_message': {
            f'{Path(k[0]).name}:{k[1]}({k[2]})': round(v[2] / count * 1e6, 1)
            for k, v in top},
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; return 0 (1 when the nodes could not be measured)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='3 s per rate')
    parser.add_argument('--duration', type=float, default=30.0, help='seconds per rate')
    parser.add_argument('--rates', type=float, nargs='+', default=list(RATES),
                        help='publish rates [Hz]')
    parser.add_argument('--threshold', type=float, default=2.0,
                        help="detector threshold [N·m] (about the identified calibration's)")
    parser.add_argument('--out', help='result file (default bench/results/latency.json)')
    parser.add_argument('--no-profile', action='store_true',
                        help="skip the in-process profile of the detector's callback")
    args = parser.parse_args(argv)
    duration = 3.0 if args.quick else args.duration
    load_before = load_average()
    results = measure(args.rates, duration, args.threshold)
    if not args.no_profile:
        from nullspace_collision.sim import Simulator

        samples = Simulator('free_motion', seed=0).run()
        results['callback_profile'] = profile_callback(samples, 500 if args.quick else 3000,
                                                       args.threshold)
    rows = []
    for rate, r in results['rates'].items():
        for label in ('relay', 'detector'):
            v = r[label]
            got = v['received'] if label == 'relay' else v['collision_received']
            rows.append([rate, label, v['p50_us'], v['p99_us'], v['max_us'], got,
                         v['dropped'], r['p99_ratio'] if label == 'detector' else ''])
    print()
    print_table(['rate [Hz]', 'path', 'p50 [µs]', 'p99 [µs]', 'max [µs]', 'received',
                 'dropped', 'p99 / relay p99'], rows)
    for rate, r in results['rates'].items():
        v = r['detector']
        print(f"{rate} Hz: detector latency measured on {v['latency_measured']} flags "
              f"({100 * v['latency_coverage']:.1f} %); ~/null_space_torque received "
              f"{v['null_space_torque_received']}/{r['published']}; publish lateness p99 "
              f"{r['publish_lateness']['p99_us']} µs")
    verdict = {}
    for rate, r in results['rates'].items():
        ratio = r['p99_ratio']
        verdict[rate] = {
            'p99_ratio': ratio,
            'ratio_met': ratio is not None and ratio <= TARGET_RATIO,
            'detector_dropped': r['detector']['dropped'],
        }
    payload: dict[str, Any] = {
        'description': ('detector node input-to-flag latency (JointState publish -> '
                        '~/collision reception) against a bare relay, both subscribed to the '
                        'same stream at the same time; DDS reception timestamps in the bench '
                        'process; loopback only.'),
        'quick': args.quick,
        'duration_s_per_rate': duration,
        'target': {'p99_ratio_max': TARGET_RATIO, 'drops_at_1khz': 0},
        'load_average': {'before': load_before, 'after': load_average()},
        **results,
        'verdict': verdict,
    }
    profile = results.get('callback_profile')
    if profile:
        print(f"\ndetector callback in-process: p50 {profile['callback_unprofiled']['p50_us']} "
              f"µs, p99 {profile['callback_unprofiled']['p99_us']} µs per message; "
              + ', '.join(f'{k} {v} µs' for k, v in
                          profile['cumulative_us_per_message'].items()) + ' (profiled)')
    print(f'\nwrote {save(payload, args.out, NAME)}')
    for rate, v in verdict.items():
        print(f"{rate} Hz: p99 ratio {v['p99_ratio']} (target <= {TARGET_RATIO}: "
              f"{'met' if v['ratio_met'] else 'MISSED'}), detector dropped "
              f"{v['detector_dropped']}")
    print(f'load {payload["load_average"]}')
    return 0 if results['rates'] else 1


if __name__ == '__main__':
    sys.exit(main())
