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
process, same clock): the receiving executor's own delay is not counted. The detector's side
is ``~/collision_stamped`` (diagnostic_msgs/DiagnosticArray), the decision published with
its input's header. Each input's stamp is its publish time, unique, so the stamp tells which
input an output answers; ``frame_id`` stays the same, as a driver's does (the detector's
fast path for a stream of one layout). Dropped = published inputs whose output never came
back. Everything stays on loopback
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) in a ROS domain of this run's own (a file lock
shared with the tests). Writes ``bench/results/latency.json``.

Run: ``.venv/bin/python bench/latency.py`` (``--quick``: 3 s per rate).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import os
from pathlib import Path
import struct
import sys
import tempfile
import time
from typing import Any

from benchinfo import print_table, write_result
from detection_quality import identified_config, load_average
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
#: A serialized header after the CDR encapsulation: stamp (sec, nanosec), frame_id length.
_HEADER = struct.Struct('<iII')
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

        self.node = Node('latency_bench', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=5000)
        self.publisher = self.node.create_publisher(JointState, 'joint_states', 10)
        self.relay: list[tuple[int, int]] = []
        self.decisions: list[tuple[int, int]] = []
        self.diagnostics: dict[str, str] = {}
        # Callbacks that take (msg, info) get the rmw message info (rclpy >= Iron).
        self.subscriptions = [
            self.node.create_subscription(JointState, '/relay/joint_states', self._on_relay,
                                          deep, raw=True),
            self.node.create_subscription(DiagnosticArray, '/detector/collision_stamped',
                                          self._on_decision, deep, raw=True),
        ]
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      10)
        self.msg = JointState()
        self.msg.name = [f'joint{i}' for i in range(1, 7)]
        self.msg.header.frame_id = 'base'
        self.q = samples.q.tolist()
        self.dq = samples.dq.tolist()
        self.effort = samples.effort.tolist()
        self.sent: dict[int, int] = {}
        self.seq_of: dict[int, int] = {}
        self.seq = 0

    # -- receivers (DDS reception time, from the message info) -------------------------------
    # Both outputs are taken serialized, and a callback takes everything queued: at 1 kHz
    # this one process publishes and receives two streams, and decoding each message (one
    # executor round trip each) made it fall behind until its own queues overflowed (about
    # half of the outputs at 1 kHz counted as dropped although the nodes had sent them). The
    # reception time is the rmw's, stamped on arrival, whenever the message is taken.
    def _taken(self, index: int, data: bytes, info: dict[str, Any]) -> list[tuple[int, int]]:
        """Return (input number, reception ns) of ``data`` and of what is queued behind it.

        The input number comes from the header's stamp; -1 for a header with an empty
        ``frame_id`` (a fail-safe decision with no sample).
        """
        sub, out = self.subscriptions[index], []
        while True:
            sec, nanosec, length = _HEADER.unpack_from(data, 4)
            seq = self.seq_of.get(sec * 1_000_000_000 + nanosec, -1) if length > 1 else -1
            out.append((seq, info['received_timestamp']))
            with sub.handle:
                item = sub.handle.take_message(sub.msg_type, True)
            if item is None:
                return out
            data, info = item

    def _on_relay(self, data: bytes, info: dict[str, Any]) -> None:
        self.relay.extend(self._taken(0, data, info))

    def _on_decision(self, data: bytes, info: dict[str, Any]) -> None:
        self.decisions.extend(self._taken(1, data, info))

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
        wall = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(wall, 1_000_000_000)
        self.seq_of[wall] = seq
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

        Both by input number: the relay's copy of the input, the detector's stamped
        decision on it (a fail-safe one counts: it is that input's answer).
        """
        low, high = seqs.start, seqs.stop
        out: dict[str, Any] = {'published': len(seqs)}
        for label, pairs in (('relay', self.relay), ('detector', self.decisions)):
            got = {s: t for s, t in pairs if low <= s < high}
            lat = np.array([(got[s] - self.sent[s]) / 1000.0 for s in seqs if s in got])
            out[label] = {**percentiles(lat), 'received': int(lat.size),
                          'dropped': len(seqs) - int(lat.size)}
        return out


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
    (no backlog), serialized as the node's raw subscription takes them. Returns the
    callback's cost per message and the cumulative cost of its parts [µs]: reading the
    message, the pipeline step, and the publishes; beside it the bare relay's work on the same
    messages (rclpy's deserialization, as its subscription takes them, and its publish).
    """
    import cProfile
    import pstats

    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import deserialize_message, serialize_message
    from relay_node import RelayNode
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
        stamp = time.time_ns()
        serial = 0

        def message(k: int) -> bytes:
            """Return input ``k`` serialized, as the node's raw subscription takes it."""
            nonlocal serial
            serial += 1
            msg = JointState()
            msg.name = [f'joint{i}' for i in range(1, 7)]
            msg.position = samples.q[k % len(samples.q)].tolist()
            msg.velocity = samples.dq[k % len(samples.q)].tolist()
            msg.effort = samples.effort[k % len(samples.q)].tolist()
            msg.header.frame_id = 'base'
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                stamp + serial * 1_000_000, 1_000_000_000)
            return serialize_message(msg)

        def info() -> dict[str, Any]:
            now = time.time_ns()
            return {'publication_sequence_number': serial, 'source_timestamp': now,
                    'received_timestamp': now, 'reception_sequence_number': None}

        def timed(work: Callable[..., Any], prepare: Callable[[int], tuple[Any, ...]],
                  warmup: int = 200) -> np.ndarray:
            """Return ``work(*prepare(k))``'s time [µs] for ``count`` inputs, after a warm-up."""
            for k in range(warmup):
                work(*prepare(k))
            clock = time.perf_counter_ns
            out = np.empty(count)
            for k in range(count):
                args = prepare(k)
                start = clock()
                work(*args)
                out[k] = (clock() - start) / 1000.0
            return out

        plain = timed(callback, lambda k: (message(k), info()))
        relay = RelayNode(context=context)
        relay_callback = relay.subscription.callback  # rclpy deserializes, then this runs
        relayed = timed(lambda data: relay_callback(deserialize_message(data, JointState)),
                        lambda k: (message(k),))
        relay.destroy_node()
        inputs = [(message(k), info()) for k in range(count)]
        profiler = cProfile.Profile()
        profiler.enable()
        for data, meta in inputs:
            callback(data, meta)
        profiler.disable()
        stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
        parts = {'read (RawJointStateReader.read)': ('conversions.py', ('read',)),
                 'pipeline (DetectionPipeline.step/process)': ('core/detector.py',
                                                               ('step', 'process')),
                 'publish (rclpy Publisher.publish)': ('rclpy/publisher.py', ('publish',))}
        cumulative = {}
        for label, (file, names) in parts.items():
            total = sum(v[3] for k, v in stats.items()
                        if k[0].endswith(file) and k[2] in names)
            cumulative[label] = round(total / count * 1e6, 1)
        cumulative['everything (profiled)'] = round(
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
        'relay_callback_unprofiled': percentiles(relayed),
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
    parser.add_argument('--repeat', type=int, default=1,
                        help='measure every rate this many times (each run its own nodes); '
                        'the verdict counts the runs that met the target')
    parser.add_argument('--no-profile', action='store_true',
                        help="skip the in-process profile of the detector's callback")
    args = parser.parse_args(argv)
    duration = 3.0 if args.quick else args.duration
    load_before = load_average()
    runs = []
    for k in range(max(1, args.repeat)):
        if args.repeat > 1:
            print(f'run {k + 1} of {args.repeat}', flush=True)
        runs.append(measure(args.rates, duration, args.threshold))
    results = runs[-1]
    if not args.no_profile:
        from nullspace_collision.sim import Simulator

        samples = Simulator('free_motion', seed=0).run()
        results['callback_profile'] = profile_callback(samples, 500 if args.quick else 3000,
                                                       args.threshold)
    rows = []
    for rate, r in results['rates'].items():
        for label in ('relay', 'detector'):
            v = r[label]
            rows.append([rate, label, v['p50_us'], v['p99_us'], v['max_us'], v['received'],
                         v['dropped'], r['p99_ratio'] if label == 'detector' else ''])
    print()
    print_table(['rate [Hz]', 'path', 'p50 [µs]', 'p99 [µs]', 'max [µs]', 'received',
                 'dropped', 'p99 / relay p99'], rows)
    for rate, r in results['rates'].items():
        print(f"{rate} Hz: publish lateness p99 {r['publish_lateness']['p99_us']} µs")
    verdict = {}
    for rate in results['rates']:
        ratios = [run['rates'][rate]['p99_ratio'] for run in runs]
        met = [r is not None and r <= TARGET_RATIO for r in ratios]
        verdict[rate] = {
            'p99_ratio': ratios[-1] if len(runs) == 1 else ratios,
            'ratio_met': all(met),
            'runs_met': f'{sum(met)} of {len(runs)}',
            'detector_dropped': [run['rates'][rate]['detector']['dropped'] for run in runs],
        }
    payload: dict[str, Any] = {
        'description': ('detector node input-to-decision latency (JointState publish -> '
                        '~/collision_stamped reception) against a bare relay, both '
                        'subscribed to the same stream at the same time; DDS reception '
                        'timestamps in the bench process; loopback only.'),
        'quick': args.quick,
        'duration_s_per_rate': duration,
        'target': {'p99_ratio_max': TARGET_RATIO, 'drops_at_1khz': 0},
        'load_average': {'before': load_before, 'after': load_average()},
        **results,
        'runs': [{'load_average_before': {rate: r['load_average_before']
                                          for rate, r in run['rates'].items()},
                  'rates': {rate: {'relay_p99_us': r['relay']['p99_us'],
                                   'detector_p99_us': r['detector']['p99_us'],
                                   'p99_ratio': r['p99_ratio'],
                                   'dropped': [r['relay']['dropped'],
                                               r['detector']['dropped']]}
                            for rate, r in run['rates'].items()}}
                 for run in runs],
        'verdict': verdict,
    }
    profile = results.get('callback_profile')
    if profile:
        print(f"\ndetector callback in-process: p50 {profile['callback_unprofiled']['p50_us']} "
              f"µs, p99 {profile['callback_unprofiled']['p99_us']} µs per message; "
              + ', '.join(f'{k} {v} µs' for k, v in
                          profile['cumulative_us_per_message'].items()) + ' (profiled); relay '
              f"(deserialize and publish): p50 {profile['relay_callback_unprofiled']['p50_us']} "
              f"µs, p99 {profile['relay_callback_unprofiled']['p99_us']} µs")
    print(f'\nwrote {write_result(NAME, payload, args.out)}')
    for rate, v in verdict.items():
        print(f"{rate} Hz: p99 ratio {v['p99_ratio']} (target <= {TARGET_RATIO}: "
              f"{v['runs_met']} runs met), detector dropped {v['detector_dropped']}")
    print(f'load {payload["load_average"]}')
    return 0 if results['rates'] else 1


if __name__ == '__main__':
    sys.exit(main())
