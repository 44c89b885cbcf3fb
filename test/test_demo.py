# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.commands.demo: the mock and the detector, end to end.

The demo runs as ``nullspace-collision demo`` in a subprocess: it starts the mock and the
detector as processes of their own on a ROS domain it picks (loopback only), with the
shipped parameters, and the test reads its JSON summary. Its summary of joined samples is
tested on samples built here: the same analysis as ``analyze``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import pytest

from nullspace_collision.commands.demo import format_summary, summarize
from nullspace_collision.config import load_detector_config
from nullspace_collision.detector_setup import detector_setup
from nullspace_collision.exceptions import InvalidValue
from nullspace_collision.live_recording import LiveSample
from nullspace_collision.sim import Simulator

BIN = Path(sys.executable).parent
#: The U cycle's link6 collision (No.1, 2.06-3.07 s) and the TCP's manipulation (No.6,
#: 21.97-22.91 s) both fall in the first 24 s.
DURATION = 24.0
PERIOD_NS = 10_000_000


def alive(pid: int) -> bool:
    """Tell whether a process exists (and is not a zombie)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().split(')')[-1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def child_pids(text: str) -> list[int]:
    """Return the pids the demo says it started."""
    return [int(p) for p in re.findall(r'\(pid (\d+)\)', text)]


def demo_command(*args: str) -> list[str]:
    """Return the demo's command line."""
    return [str(BIN / 'nullspace-collision'), 'demo', *args]


def test_demo_flags_every_collision_and_no_manipulation():
    """On the U cycle: each collision phase detected, none of the manipulation flagged."""
    result = subprocess.run(demo_command('--duration', str(DURATION), '--json'),
                            capture_output=True, text=True, timeout=180,
                            env=dict(os.environ))
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads(result.stdout)
    assert summary['scenario'] == 'paper_u_cycle' and not summary['interrupted']
    assert summary['samples_expected'] == round(DURATION * 100)
    assert summary['samples'] >= 0.98 * summary['samples_expected']
    collisions = summary['collisions']
    assert len(collisions) >= 1
    assert summary['detected'] == len(collisions) and summary['missed'] == 0
    for collision in collisions:
        assert collision['command'] in (1, 2)
        assert collision['delay_ms'] is not None and collision['delay_ms'] >= 0.0
        assert collision['delay_samples'] == round(collision['delay_ms'] / 10.0)
    assert summary['manipulations'], 'the run should reach the No.6 press'
    for manipulation in summary['manipulations']:
        assert manipulation['command'] in (5, 6)
        assert manipulation['flagged_samples'] == 0
        assert manipulation['peak_force_n'] > 30.0
    assert summary['false_alarms']['count'] == 0, summary['events']
    assert summary['collision_free']['max_norm_nm'] < summary['detector']['threshold_nm']
    assert summary['samples_unmatched'] >= 0 and summary['fail_safe_samples'] == 0
    assert summary['processing_p50_us'] is not None and summary['processing_p50_us'] > 0
    assert 1 <= summary['domain_id'] <= 100
    # Live lines went to stderr, and both children are gone.
    assert 'COLLISION' in result.stderr and 'truth: collision' in result.stderr
    pids = child_pids(result.stderr)
    assert len(pids) == 2 and not any(alive(p) for p in pids)


def test_demo_stops_its_children_on_ctrl_c():
    """SIGINT during the run: exit 130, a summary marked interrupted, no child left."""
    process = subprocess.Popen(demo_command('--duration', '600', '--threshold', '2', '--json'),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=dict(os.environ))
    seen = ''
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:  # wait for the first live line of the stream
            line = process.stderr.readline()
            if not line:
                break
            seen += line
            if ' s  No.' in line:
                break
        assert ' s  No.' in seen, seen
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130, err[-2000:]
    summary = json.loads(out)
    assert summary['interrupted'] and summary['samples'] >= 1
    pids = child_pids(seen + err)
    assert len(pids) == 2 and not any(alive(p) for p in pids)


def samples(truth, flags, manipulation=None, stale=()):
    """Return LiveSamples 10 ms apart; flagged samples have ||tau_n|| 3, others 1.

    Indices in ``stale`` are decisions the detector's fail-safe took (a collision flag).
    """
    manipulation = manipulation or [0.0] * len(truth)
    out = []
    for k, (t, f, m) in enumerate(zip(truth, flags, manipulation, strict=True)):
        norm = 3.0 if f else 1.0
        out.append(LiveSample(
            stamp_ns=1_000_000_000 + k * PERIOD_NS, received_ns=k * PERIOD_NS,
            q=(0.0,) * 6, dq=(0.0,) * 6, effort=(0.0,) * 6, decision=bool(f) or k in stale,
            fail_safe=k in stale, tau_n=(norm,) + (0.0,) * 5, tau_ext=(norm,) + (0.0,) * 5,
            collision_wrench=(5.0 if t else 0.0,) + (0.0,) * 5,
            manipulation_wrench=(0.0, 0.0, m, 0.0, 0.0, 0.0), command=1 + k // 10))
    return out


def summary_of(live, debounce=1, **kwargs):
    """Return the demo's summary of ``live`` with threshold 2 and ``debounce``."""
    setup = detector_setup(threshold=2.0)
    setup = type(setup)(setup.config.with_changes({'debounce_samples': debounce}),
                        setup.source, setup.threshold_note)
    return summarize(live, setup, expected=len(live), **kwargs)


def test_summary_counts_detections_delays_and_false_alarms():
    """A late flag is a detection with its delay; a flag away from collisions is a false alarm."""
    truth = [0] * 5 + [1] * 10 + [0] * 10 + [1] * 5 + [0] * 10
    flags = [0] * 8 + [1] * 9 + [0] * 15 + [1, 1] + [0] * 6
    summary = summary_of(samples(truth, flags))
    first, second = summary['collisions']
    assert summary['detected'] == 1 and summary['missed'] == 1
    assert first['detected'] and first['delay_samples'] == 3 and first['delay_ms'] == 30.0
    assert not second['detected'] and second['delay_ms'] is None
    assert summary['false_alarms']['count'] == 1
    alarm = summary['events'][summary['false_alarms']['events'][0] - 1]
    assert alarm['samples'] == 2 and alarm['ground_truth'] == 'none'


def test_summary_allows_a_debounced_flag_just_after_the_collision():
    """With debounce d, a flag up to d - 1 samples after a collision ends is its detection."""
    truth = [0] * 3 + [1] * 4 + [0] * 10
    flags = [0] * 8 + [1] + [0] * 8
    strict = summary_of(samples(truth, flags))
    lenient = summary_of(samples(truth, flags), debounce=3)
    assert strict['detected'] == 0 and strict['false_alarms']['count'] == 1
    assert lenient['detected'] == 1 and lenient['false_alarms']['count'] == 0
    assert lenient['collisions'][0]['delay_samples'] == 5


def test_summary_reports_flags_in_manipulation_phases():
    """Flags during a manipulation force are counted in that phase (and as false alarms)."""
    truth = [0] * 12
    manip = [0.0] * 3 + [20.0] * 6 + [0.0] * 3
    flags = [0] * 5 + [1] * 2 + [0] * 5
    summary = summary_of(samples(truth, flags, manip))
    assert [m['flagged_samples'] for m in summary['manipulations']] == [2]
    assert summary['manipulations'][0]['peak_force_n'] == 20.0
    assert summary['false_alarms'] == {'count': 1, 'during_manipulation': 1, 'events': [1]}


def test_summary_tells_fail_safe_flags_from_detections():
    """A flag the detector's fail-safe raised is counted apart, not a detection or false alarm."""
    truth = [0] * 10
    flags = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0]
    summary = summary_of(samples(truth, flags, stale=(2, 3)), fail_safe_alarms=4)
    assert summary['fail_safe_samples'] == 2 and summary['fail_safe_alarms'] == 4
    assert summary['false_alarms']['count'] == 1 and summary['events'][0]['start_s'] == 0.06
    text = format_summary(summary)
    assert '2 sample(s) flagged and 4 message(s) between samples' in text
    assert 'false alarms 1' in text


def test_an_empty_run_has_a_summary():
    """No sample received (interrupted at once): a summary saying so, no analysis."""
    summary = summary_of([], interrupted=True)
    assert summary['samples'] == 0 and summary['interrupted']
    assert 'samples     0 of 0 sent' in format_summary(summary)


def test_the_automatic_threshold_is_the_paper_rule_on_a_collision_free_run():
    """A threshold of 'auto' is sigma = 1.2 x max ||tau_n|| of a free simulated run."""
    setup = detector_setup(threshold='auto', scenario='paper_u_cycle')
    cal = setup.calibration
    assert setup.config.threshold == pytest.approx(1.2 * cal['max_norm'])
    run = Simulator('paper_u_cycle', seed=cal['seed']).run()
    assert cal['excluded'] == int(run.collision.sum()) > 0
    assert cal['samples'] == len(run) - cal['excluded']
    nominal = load_detector_config(Path(__file__).resolve().parents[1] / 'config'
                                   / 'xarm6_nominal.yaml')
    assert setup.config.tcp_offset == nominal.tcp_offset


@pytest.mark.parametrize('threshold', [True, 'abc', [1.0]])
def test_a_threshold_that_is_no_number_nor_auto_is_refused(threshold: object) -> None:
    """A bool, another word or a list is not a threshold: an error that names the threshold."""
    with pytest.raises(InvalidValue, match='threshold'):
        detector_setup(threshold=threshold)  # type: ignore[arg-type]


def test_the_shipped_mock_parameters_hold_the_calibrated_threshold():
    """config/xarm6_mock_detector.yaml is the mock's compensation and its 'auto' threshold.

    Its threshold line is what its header's calibrate command writes: the paper's rule on the
    collision-free run, rounded up to the next 0.001 N·m (within a CPU's rounding of it).
    """
    shipped = detector_setup()
    assert shipped.calibration == {} and 'xarm6_mock_detector.yaml' in shipped.source
    assert shipped.config.gravity_compensation == 'identified'
    assert shipped.config.friction_compensation and shipped.config.effort_unit == 'current'
    auto = detector_setup(threshold='auto').config.threshold
    assert auto <= shipped.config.threshold <= auto + 1e-3 + 1e-9
