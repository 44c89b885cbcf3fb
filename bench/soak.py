# SPDX-License-Identifier: BSD-3-Clause
r"""Soak test of the ``detector`` node: a 1 kHz stream for minutes; drops, memory and CPU.

The detector runs as a real process (the shipped parameters with the mock's identified
compensation, as ``nullspace-collision demo`` runs it) on a ROS domain of its own, DDS on
loopback. This script publishes ``joint_states`` at ``--rate`` (1 kHz) from a window of the
simulated xArm 6's U cycle at that rate, looped with stamps that keep increasing, like the
xarm_ros2 driver would (reliable, depth 10), and meanwhile:

* runs ``bench/relay_node.py`` (a bare rclpy relay: subscribe ``joint_states``, republish it)
  on the same stream beside the detector, its output subscribed by this script as the
  detector's are, so that the detector's CPU has a floor to be compared with (``--no-relay``
  leaves it out);
* samples the detector's resident set size (``VmRSS`` of ``/proc/<pid>/status``) and the CPU
  time of both nodes (``/proc/<pid>/stat``) every ``--sample-every`` seconds;
* counts the detector's ``~/null_space_torque_norm`` outputs, and keeps its last
  ``/diagnostics`` (messages received, processed, invalid, lost by sequence gaps...).

After a warm-up (10 s; discovery and first allocations) it reports:

* drops: messages published minus messages the detector received (its own count; its
  sequence-gap counter must agree), and invalid ones — the target is 0;
* memory: the RSS growth from the end of the warm-up to the end, and the least-squares slope
  [MB/min] — the target is a growth under 5 MB;
* CPU: the detector's and the relay's CPU time over the wall time (share of one core), their
  ratio (the target is at most 1.0), and this script's;
* the machine's load average at the start and the end (the machine may be shared).

Writes ``bench/results/soak.json`` (or ``--out``); exit code 1 when a target is missed.

Run: ``.venv/bin/python bench/soak.py`` (10 minutes; ``--minutes M``; ``--quick``: 5 s).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import os
from pathlib import Path
import resource
import sys
import tempfile
import time
from typing import Any

from benchinfo import print_table, write_result
import numpy as np

NAME = 'soak'
GROWTH_LIMIT_MB = 5.0
#: Target: the detector's CPU at most this times the bare relay's on the same stream.
CPU_RATIO_LIMIT = 1.0
DISCOVERY_TIMEOUT = 60.0
#: Pause before the counting callbacks take what is queued [s] (see ``Watcher._drain``).
DRAIN_PAUSE = 0.02
DETECTOR_PREFIX = '/detector'


def rss_bytes(pid: int) -> int:
    """Return the resident set size of process ``pid`` [bytes] (Linux ``/proc``)."""
    with open(f'/proc/{pid}/status', encoding='ascii') as handle:
        for line in handle:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f'no VmRSS for pid {pid}')


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time of process ``pid`` so far [s] (Linux ``/proc``)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as handle:
        fields = handle.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def own_cpu_seconds() -> float:
    """Return this process's user + system CPU time so far [s]."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def load_average() -> list[float]:
    """Return the 1, 5 and 15 min load averages, rounded."""
    return [round(v, 2) for v in os.getloadavg()]


class Watcher:
    """The soak's ROS side: a JointState publisher, and the detector's outputs counted.

    Args:
        domain: the ROS domain.
    """

    def __init__(self, domain: int, relay: bool) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from nullspace_collision.nodes.spinning import BackgroundSpinner

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('soak', context=self.context)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(JointState, 'joint_states', reliable)
        self.outputs = 0
        self.relayed = 0
        self.readers = 2 if relay else 1
        self.diagnostics: dict[str, str] = {}
        self.diagnostic_count = 0
        self.level = b'\x00'
        self.message = ''
        self.levels: dict[int, int] = {}
        self.streaming = False
        self.stream_levels: dict[int, int] = {}
        self.stream_problems: list[str] = []
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.subs = [
            self.node.create_subscription(Float64, f'{DETECTOR_PREFIX}/null_space_torque_norm',
                                          self._on_norm, deep, raw=True),
            self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10),
        ]
        if relay:  # taken raw: counting it must not cost this script a JointState decode
            self.subs.append(self.node.create_subscription(
                JointState, '/relay/joint_states', self._on_relayed, deep, raw=True))
        self.spinner = BackgroundSpinner(self.node)

    def _drain(self, index: int) -> int:
        """Return 1 + the messages queued on ``subs[index]`` after a short pause, taken.

        One executor wake-up per ``DRAIN_PAUSE`` instead of one per message: this script
        publishes at 1 kHz and counts two 1 kHz streams in one Python process; counting
        message by message, it fell behind and its own queues overflowed (927 of 600,000
        outputs "lost" on the receiving side although the detector published them all).
        """
        time.sleep(DRAIN_PAUSE)
        sub, count = self.subs[index], 1
        while True:
            with sub.handle:
                item = sub.handle.take_message(sub.msg_type, True)
            if item is None:
                return count
            count += 1

    def _on_norm(self, msg: bytes) -> None:
        self.outputs += self._drain(0)

    def _on_relayed(self, msg: bytes) -> None:
        self.relayed += self._drain(2)

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            if 'detector' in status.name:
                self.diagnostics = {kv.key: kv.value for kv in status.values}
                self.diagnostic_count += 1
                self.level, self.message = status.level, status.message
                level = int.from_bytes(status.level, 'big')
                self.levels[level] = self.levels.get(level, 0) + 1
                if self.streaming:
                    self.stream_levels[level] = self.stream_levels.get(level, 0) + 1
                    if level and len(self.stream_problems) < 5:
                        self.stream_problems.append(status.message)

    def wait_connected(self, timeout: float) -> None:
        """Wait until the detector and this node see each other, both ways."""
        end = time.monotonic() + timeout
        while not (self.pub.get_subscription_count() >= self.readers
                   and all(s.get_publisher_count() > 0 for s in self.subs)
                   and self.diagnostic_count > 0):
            if time.monotonic() > end:
                raise RuntimeError(f'the nodes did not appear within {timeout:g} s')
            time.sleep(0.05)

    def close(self) -> None:
        """Stop spinning and shut the context down."""
        self.spinner.stop()
        self.node.destroy_node()
        self.context.try_shutdown()


def make_messages(rate_hz: float, window_s: float) -> list[Any]:
    """Return the messages of a window of the simulated U cycle at ``rate_hz`` (to be looped)."""
    from nullspace_collision.nodes.conversions import joint_state
    from nullspace_collision.sim import Simulator

    run = Simulator('paper_u_cycle', seed=0, rate_hz=rate_hz).run(window_s)
    return [joint_state(run.joint_names, stamp=0, position=run.q[k], velocity=run.dq[k],
                        effort=run.effort[k], frame_id='joint-state data')
            for k in range(run.q.shape[0])]


def detector_params(folder: Path, threshold: float) -> tuple[Path, float]:
    """Write the detector parameters ``demo`` uses (the mock's compensation).

    Returns:
        The file, and its ``stale_timeout`` [s].
    """
    from nullspace_collision.detector_setup import detector_setup, write_ros_params

    config = detector_setup(threshold=threshold, scenario='paper_u_cycle').config
    return write_ros_params(config, folder / 'detector.yaml'), config.stale_timeout


def stream(watcher: Watcher, messages: list[Any], rate_hz: float, duration: float,
           pid: int, sample_every: float, relay_pid: int | None) -> dict[str, Any]:
    """Publish for ``duration`` seconds at ``rate_hz``; sample the nodes; return the record."""
    from nullspace_collision.nodes.conversions import ns_to_stamp

    period_ns = round(1e9 / rate_hz)
    total = round(duration * rate_hz)
    stamp0 = time.time_ns()
    samples: list[tuple[float, int, float, float]] = []

    def sample(now: float) -> None:
        relay_cpu = cpu_seconds(relay_pid) if relay_pid is not None else float('nan')
        samples.append((now - start, rss_bytes(pid), cpu_seconds(pid), relay_cpu))

    start = time.perf_counter()
    next_sample = start
    lateness = np.zeros(total)
    for k in range(total):
        due = start + k / rate_hz
        now = time.perf_counter()
        if now < due:
            time.sleep(due - now)
            now = time.perf_counter()
        lateness[k] = now - due
        msg = messages[k % len(messages)]
        msg.header.stamp = ns_to_stamp(stamp0 + k * period_ns)
        watcher.pub.publish(msg)
        if now >= next_sample:
            sample(now)
            next_sample += sample_every
    end = time.perf_counter()
    sample(end)
    return {'published': total, 'wall_s': end - start, 'samples': samples,
            'lateness_s': lateness}


def summarise(record: dict[str, Any], watcher: Watcher, warmup: float, own_cpu: float,
              stale_timeout: float) -> dict[str, Any]:
    """Return the figures of a run (see the module docstring)."""
    t, rss, cpu, relay_cpu = (np.array(col, dtype=float)
                              for col in zip(*record['samples'], strict=True))
    after = t >= warmup
    if after.sum() < 2:
        after = np.ones_like(t, dtype=bool)
    t_w, rss_w, cpu_w, relay_w = t[after], rss[after], cpu[after], relay_cpu[after]
    growth_mb = float(rss_w[-1] - rss_w[0]) / 1e6
    slope = float(np.polyfit(t_w / 60.0, rss_w / 1e6, 1)[0]) if t_w.size >= 3 else 0.0
    span = float(t_w[-1] - t_w[0]) or float('nan')
    d = watcher.diagnostics
    received = int(d.get('messages received', -1))
    published = int(record['published'])
    lateness = record['lateness_s']
    detector_share = float(cpu_w[-1] - cpu_w[0]) / span
    relay_share = float(relay_w[-1] - relay_w[0]) / span
    return {
        'published': published,
        'rate_hz_achieved': round(published / record['wall_s'], 2),
        'publish_lateness_ms': {'p50': round(float(np.percentile(lateness, 50)) * 1e3, 3),
                                'p99': round(float(np.percentile(lateness, 99)) * 1e3, 3),
                                'max': round(float(lateness.max()) * 1e3, 3),
                                'over_stale_timeout': int(np.sum(lateness > stale_timeout))},
        'detector': {
            'received': received,
            'processed': int(d.get('messages processed', -1)),
            'invalid': int(d.get('messages invalid', -1)),
            'lost_sequence_gaps': int(d.get('messages lost (sequence gaps)', -1)),
            'lost_dds_event': int(d.get('messages lost (DDS)', -1)),
            'dropped': published - received,
            'largest_backlog_taken_at_once': int(d.get('largest backlog taken at once', -1)),
            'fail_safe_collisions_sent': int(d.get('fail-safe collisions sent', -1)),
            'processing_p50_us': d.get('processing p50 [us]'),
            'processing_p99_us': d.get('processing p99 [us]'),
            'last_level': int.from_bytes(watcher.level, 'big'),
            'last_message': watcher.message,
            'diagnostic_levels_seen': {str(k): v for k, v in sorted(watcher.levels.items())},
            'diagnostic_levels_while_streaming': {
                str(k): v for k, v in sorted(watcher.stream_levels.items())},
            'first_problems_while_streaming': watcher.stream_problems,
        },
        'outputs_received_by_soak': watcher.outputs,
        'relayed_received_by_soak': watcher.relayed,
        'memory': {
            'rss_start_mb': round(float(rss[0]) / 1e6, 2),
            'rss_after_warmup_mb': round(float(rss_w[0]) / 1e6, 2),
            'rss_end_mb': round(float(rss[-1]) / 1e6, 2),
            'growth_after_warmup_mb': round(growth_mb, 3),
            'slope_mb_per_min': round(slope, 4),
            'samples': int(t.size),
            'series_s_mb': [[round(float(a), 1), round(float(b) / 1e6, 3)]
                            for a, b in zip(t, rss, strict=True)],
        },
        'cpu': {
            'detector_share_of_one_core': round(detector_share, 4),
            'relay_share_of_one_core': (round(relay_share, 4)
                                        if np.isfinite(relay_share) else None),
            'detector_over_relay': (round(detector_share / relay_share, 3)
                                    if np.isfinite(relay_share) and relay_share else None),
            'soak_script_share_of_one_core': round(own_cpu / record['wall_s'], 4),
        },
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the soak; return 0 when every target is met."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='run length [min]')
    parser.add_argument('--quick', action='store_true', help='5 s (a smoke run)')
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate [Hz]')
    parser.add_argument('--threshold', type=float, default=7.2, help='detector threshold [N·m]')
    parser.add_argument('--sample-every', type=float, default=None,
                        help='RSS/CPU sampling period [s] (default 5, quick 0.5)')
    parser.add_argument('--executor', choices=('single', 'multi', 'events'),
                        help="spin both nodes with this rclpy executor (bench/executor_node.py)"
                        " instead of the shipped rclpy.spin")
    parser.add_argument('--no-relay', action='store_true',
                        help='leave out the bare relay that gives the CPU its floor')
    parser.add_argument('--out', help=f'result file (default bench/results/{NAME}.json)')
    args = parser.parse_args(argv)
    duration = 5.0 if args.quick else args.minutes * 60.0
    warmup = 1.0 if args.quick else min(10.0, 0.2 * duration)
    sample_every = args.sample_every or (0.5 if args.quick else 5.0)
    window_s = 2.0 if args.quick else 4.0

    from nullspace_collision.supervisor import Child, DomainLease, ros_environment

    load_before = load_average()
    lease = DomainLease()
    env = ros_environment(lease.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    with tempfile.TemporaryDirectory(prefix='soak_') as tmp:
        folder = Path(tmp)
        params, stale_timeout = detector_params(folder, args.threshold)
        print(f'simulating a {window_s:g} s window at {args.rate:g} Hz ...', flush=True)
        messages = make_messages(args.rate, window_s)
        here = Path(__file__).resolve().parent
        detector = [sys.executable, '-m', 'nullspace_collision.nodes.detector_node']
        relay_cmd = [sys.executable, str(here / 'relay_node.py')]
        if args.executor:
            runner = [sys.executable, str(here / 'executor_node.py'), args.executor]
            detector, relay_cmd = [*runner, 'detector'], [*runner, 'relay']
        proc = Child('detector', [*detector, '--ros-args', '--params-file', str(params)],
                     env, folder / 'detector.log')
        relay = None if args.no_relay else Child('relay', relay_cmd, env, folder / 'relay.log')
        watcher = Watcher(lease.domain_id, relay is not None)
        try:
            watcher.wait_connected(DISCOVERY_TIMEOUT)
            print(f'streaming {duration:g} s at {args.rate:g} Hz to detector pid {proc.pid} '
                  f'(domain {lease.domain_id}, load {load_before}) ...', flush=True)
            cpu0 = own_cpu_seconds()
            watcher.streaming = True
            record = stream(watcher, messages, args.rate, duration, proc.pid, sample_every,
                            None if relay is None else relay.pid)
            watcher.streaming = False
            own_cpu = own_cpu_seconds() - cpu0
            seen = watcher.diagnostic_count
            end = time.monotonic() + 10.0
            # Two diagnostics after the end: the counts include the last messages.
            while watcher.diagnostic_count < seen + 2 and time.monotonic() < end:
                time.sleep(0.05)
            figures = summarise(record, watcher, warmup, own_cpu, stale_timeout)
        finally:
            watcher.close()
            exit_code = proc.stop()
            if relay is not None:
                relay.stop()
            detector_log = proc.output()
            lease.release()
    det, mem = figures['detector'], figures['memory']
    targets = {
        'no_drops': det['dropped'] == 0 and det['lost_sequence_gaps'] == 0
        and det['invalid'] == 0,
        'growth_under_5_mb': mem['growth_after_warmup_mb'] < GROWTH_LIMIT_MB,
        'detector_exit_clean': exit_code == 0,
    }
    ratio = figures['cpu']['detector_over_relay']
    if ratio is not None:
        targets['cpu_at_most_relay'] = ratio <= CPU_RATIO_LIMIT
        targets['relay_no_drops'] = figures['relayed_received_by_soak'] == figures['published']
    payload: dict[str, Any] = {
        'description': ('detector node soak: joint_states at a fixed rate from a looped window '
                        'of the simulated U cycle; drops from the detector\'s own counts, RSS '
                        'and CPU of the detector process from /proc; loopback only.'),
        'quick': args.quick,
        'duration_s': duration,
        'rate_hz': args.rate,
        'warmup_s': warmup,
        'sample_every_s': sample_every,
        'window_s': window_s,
        'threshold': args.threshold,
        'executor': args.executor or 'rclpy.spin (shipped)',
        'load_average': {'before': load_before, 'after': load_average()},
        **figures,
        'detector_exit_code': exit_code,
        'targets': {'drops': 0, 'growth_mb_max': GROWTH_LIMIT_MB,
                    'cpu_over_relay_max': CPU_RATIO_LIMIT, 'met': targets},
    }
    if not all(targets.values()):
        payload['detector_log_tail'] = detector_log[-2000:]
    print_table(['published', 'received', 'lost (gaps)', 'invalid', 'outputs seen',
                 'RSS growth [MB]', 'slope [MB/min]', 'CPU [core]', 'relay CPU [core]'],
                [[figures['published'], det['received'], det['lost_sequence_gaps'],
                  det['invalid'], figures['outputs_received_by_soak'],
                  mem['growth_after_warmup_mb'], mem['slope_mb_per_min'],
                  figures['cpu']['detector_share_of_one_core'],
                  figures['cpu']['relay_share_of_one_core']]])
    late = figures['publish_lateness_ms']
    print(f"processing p50 {det['processing_p50_us']} µs, p99 {det['processing_p99_us']} µs; "
          f"publish lateness p99 {late['p99']} ms, max {late['max']} ms "
          f"({late['over_stale_timeout']} samples later than stale_timeout); fail-safe "
          f"collisions {det['fail_safe_collisions_sent']}; load {payload['load_average']}")
    print(f'wrote {write_result(NAME, payload, args.out)}')
    for name, met in targets.items():
        print(f"{name}: {'met' if met else 'MISSED'}")
    return 0 if all(targets.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
