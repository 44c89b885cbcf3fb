# SPDX-License-Identifier: BSD-3-Clause
"""Smoke tests of the benchmark scripts: each runs its ``--quick`` configuration end to end.

The scripts run as real processes (as ``make bench`` runs them), writing into ``tmp_path``,
never into ``bench/results``. No timing is asserted: only that each script completes and
writes a result whose structure and invariants hold.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
from typing import Any

import pytest
from repo_files import REPO

BENCH = REPO / 'bench'


def run_script(name: str, tmp_path: Path, *extra: str) -> dict[str, Any]:
    """Run ``bench/<name>.py --quick --out FILE`` and return the JSON it wrote."""
    out = tmp_path / f'{name}.json'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', MPLBACKEND='Agg')
    proc = subprocess.run(
        [sys.executable, str(BENCH / f'{name}.py'), '--quick', '--out', str(out), *extra],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=240, check=False)
    assert proc.returncode == 0, (proc.stdout[-3000:], proc.stderr[-3000:])
    data: dict[str, Any] = json.loads(out.read_text(encoding='utf-8'))
    assert data['benchmark'] == name
    assert data['quick'] is True
    assert {'cpu', 'cores', 'python', 'numpy', 'pinocchio'} <= set(data['machine'])
    return data


def test_compute_quick(tmp_path: Path) -> None:
    """compute.py times every core stage and the batch engine, with ordered percentiles."""
    data = run_script('compute', tmp_path)
    assert {'estimate', 'jacobian', 'projection', 'gain', 'decision', 'step'} <= set(
        data['stages'])
    for stage in data['stages'].values():
        assert 0.0 < stage['p50_us'] <= stage['p99_us'] <= stage['max_us']
    for batch in data['batch'].values():
        assert batch['samples_per_s'] > 0
    assert len(data['load_average']['before']) == 3


def test_detection_quality_quick(tmp_path: Path) -> None:
    """Only ours ignores the tool press and misses the blind spot; every method is scored."""
    image = tmp_path / 'delay.png'
    data = run_script('detection_quality', tmp_path, '--plot', str(image))
    assert image.stat().st_size > 0
    assert {'ours', 'residual', 'mo10', 'mo50', 'ortho', 'whitened'} == set(data['methods'])
    blind = data['blind_spot']
    assert blind['relative_singular_value'] < 1e-9
    assert blind['paper_point_relative_singular_value'] > 1e-3
    assert blind['max_tau_n_per_newton_noise_free'] < 1e-9
    free = [d for d in data['detections'] if d['calibration'] == 'free']
    ours_blind = [d for d in free if d['group'] == 'blind' and d['method'] == 'ours']
    residual_blind = [d for d in free if d['group'] == 'blind' and d['method'] == 'residual']
    assert ours_blind and all(d['detected'] == 0 for d in ours_blind)
    assert any(d['detected'] for d in residual_blind)
    press = {a['method']: a for a in data['false_alarms']
             if a['group'] == 'manipulation' and a['calibration'] == 'free'}
    for ours in ('ours', 'ortho', 'whitened'):  # the same null space: the press is ignored
        assert press[ours]['manipulation_flagged'] == 0
        assert all(d['detected'] == 0 for d in free
                   if d['group'] == 'blind' and d['method'] == ours)
    assert press['residual']['manipulation_flagged'] > 0
    for row in data['detections']:
        assert row['detected'] <= row['events'] - row['masked']


def test_workspace_roc_quick(tmp_path: Path) -> None:
    """workspace_roc.py scores every method on the pushes and sweeps a monotone ROC."""
    image = tmp_path / 'roc.png'
    data = run_script('workspace_roc', tmp_path, '--plot', str(image))
    assert image.stat().st_size > 0
    assert {'ours', 'ours_unguarded', 'orthogonal', 'whitened', 'residual', 'mo20',
            'ours_dynamic', 'whitened_dynamic', 'observer_dynamic'} == set(data['methods'])
    evaluation = data['evaluation']
    assert evaluation['pushes'] > 0 and evaluation['presses'] > 0
    assert data['calibration']['seed'] not in evaluation['seeds']
    for m in data['methods'].values():
        own = m['own_rule']
        assert own['pushes'] == evaluation['pushes']
        assert 0 <= own['detected'] <= own['pushes']
        assert sum(b['pushes'] for b in own['by_force']) == own['pushes']
        assert sum(v['pushes'] for v in own['by_link'].values()) == own['pushes']
        curve = m['roc']
        assert [p['scale'] for p in curve] == sorted(p['scale'] for p in curve)
        rates = [p['detection_rate'] for p in curve]
        assert all(a >= b for a, b in zip(rates[:-1], rates[1:], strict=True))
        assert all(p['false_alarms_per_min'] >= 0.0 for p in curve)
        for limit, best in m['at_false_alarm_rate'].items():
            assert best['all']['false_alarms_per_min'] <= float(limit)
            assert 0.0 <= best['all']['detection_rate'] <= 1.0


@pytest.mark.timeout(240)
def test_latency_quick(tmp_path: Path) -> None:
    """latency.py measures the detector and the relay at every rate over loopback DDS."""
    data = run_script('latency', tmp_path)
    assert set(data['rates']) == {'100', '250', '1000'}
    for result in data['rates'].values():
        relay, detector = result['relay'], result['detector']
        assert relay['received'] > 0
        assert relay['received'] + relay['dropped'] == result['published']
        assert detector['received'] > 0
        assert detector['received'] + detector['dropped'] == result['published']
        for measured in (relay, detector):
            assert measured['p50_us'] <= measured['p99_us'] <= measured['max_us']
    assert data['exit_codes'] == {'detector': 0, 'relay': 0}
    profile = data['callback_profile']
    for key in ('callback_unprofiled', 'relay_callback_unprofiled'):
        assert 0.0 < profile[key]['p50_us'] <= profile[key]['p99_us'] <= profile[key]['max_us']


def test_contact_quick(tmp_path: Path) -> None:
    """contact.py measures the task force on the press, the second channel and the isolation."""
    data = run_script('contact', tmp_path)
    press = data['tool_force']['press_42N_10mm_s']
    assert press['static']['peak_truth_n'] > 40.0
    assert 0.0 < press['static']['rms_n'] < 5.0  # the estimate follows the press
    blind = data['blind_spot']
    assert all(v == 0 for v in blind['none']['detected'].values())  # tau_n cannot see it
    assert blind['max_task_force']['detected']['55'] == blind['max_task_force']['trials_per_force']
    assert blind['max_task_force']['press_42N_runs_flagged'] == 0
    iso = data['isolation']
    assert iso['first']['detected'] == sum(r['detected'] for r in iso['locations'].values())
    assert 0 <= iso['first']['right_link'] <= iso['first']['detected']
    for row in data['identifiability']['locations'].values():
        assert row['link'] in row['links_that_explain']  # the true point explains its torque
        assert row['min_residual2'][row['link']] < 1e-9
        assert {'link1', 'link6'} <= set(row['min_residual2'])

