# SPDX-License-Identifier: BSD-3-Clause
"""Tests of the sample bags in bags/: contents, reproducibility, and what analyze finds."""

from __future__ import annotations

from functools import cache
import json
import math
from pathlib import Path
import re
import shlex
import shutil

import numpy as np
import pytest
from repo_files import BAGS, MOCK_IDENTIFIED
import yaml

from nullspace_collision import cli
from nullspace_collision.bag.reader import open_bag, read_joint_states, read_topic_arrays
from nullspace_collision.commands.analyze import analyze_bag, summarize
from nullspace_collision.compensation_file import load_compensation
from nullspace_collision.detector_setup import detector_setup
from nullspace_collision.sim import load_scenario

README = BAGS / 'README.md'
ALL = ('/joint_states', '/mock_xarm/command_number', '/mock_xarm/ground_truth/collision',
       '/mock_xarm/ground_truth/manipulation_wrench', '/mock_xarm/ground_truth/collision_wrench')
IDENT = ALL[:3]

#: bag -> (scenario, seed, topics, samples)
MANIFEST = {
    'paper_u_cycle': ('paper_u_cycle', 1, ALL, 7950),
    'manipulation_only': ('manipulation_only', 2, ALL, 7568),
    'collision_only': ('collision_only', 3, ALL, 7582),
    'free_motion': ('free_motion', 4, ALL, 7950),
    'paper_u_cycle_fast100': ('paper_u_cycle_fast100', 5, ALL, 2152),
    'ident_friction': ('ident_friction', 11, IDENT, 10650),
    'ident_torque_constants': ('ident_torque_constants', 12, IDENT, 4688),
    'ident_gravity': ('ident_gravity', 13, IDENT, 27004),
    'ident_dynamics': ('ident_dynamics', 14, IDENT, 6000),
    'pick_and_place_free': ('pick_and_place_free', 15, IDENT, 6210),
}


def readme_command(bag: str) -> list[str]:
    """Return the README's regenerating command of ``bag`` as arguments after the program."""
    for line in README.read_text(encoding='utf-8').splitlines():
        words = shlex.split(line) if line.startswith('nullspace-collision simulate') else []
        if words and words[words.index('--bag') + 1] == f'bags/{bag}':
            return words[1:]
    raise AssertionError(f'bags/README.md has no simulate command for {bag}')


@cache
def findings(bag: str) -> dict:  # type: ignore[type-arg]
    """Return the JSON summary of analyze on a shipped bag with the default configuration."""
    setup = detector_setup()
    recording, _, found = analyze_bag(BAGS / bag, setup)
    return summarize(BAGS / bag, recording, found, setup)


# -- contents -----------------------------------------------------------------------------------
@pytest.mark.parametrize('bag', sorted(MANIFEST))
def test_bag_contents_match_the_manifest_and_readme(bag: str) -> None:
    """Each bag: under 5 MB, the listed topics with one message per sample at 100 Hz."""
    scenario, seed, topics, samples = MANIFEST[bag]
    files = [p for p in (BAGS / bag).iterdir() if p.is_file()]
    assert sum(p.stat().st_size for p in files) < 5_000_000
    with open_bag(BAGS / bag) as handle:
        assert handle.metadata is not None
        custom = handle.metadata.custom_data
        assert (custom['scenario'], custom['seed'], custom['rate_hz']) == (scenario, str(seed),
                                                                           '100')
        assert tuple(handle.topics) == topics
        assert {info.count for info in handle.topics.values()} == {samples}
    arrays = read_joint_states(BAGS / bag)
    assert arrays.names == tuple(f'joint{i}' for i in range(1, 7))
    assert np.all(np.diff(arrays.stamp_ns) == 10_000_000)
    expected = load_scenario(scenario)
    assert samples == expected.cycles * math.ceil(expected.cycle_duration * 100 - 1e-9)
    command = readme_command(bag)
    assert command[:4] == ['simulate', scenario, '--seed', str(seed)]
    assert f'`{bag}`' in README.read_text(encoding='utf-8')


#: How far a regenerated bag may stray from the shipped one. The simulator's sines, IK and
#: contact forces go through numpy's SIMD kernels and OpenBLAS, whose last bits differ from one
#: CPU to the next; the driver model then rounds to float32 and to whole mA, so now and then a
#: 1e-16 difference lands on the other side of a rounding step.
FLOAT32_STEPS = 2  # q and dq: within two float32 steps of the value
CURRENT_QUANTUM = 1e-3  # the simulated controller's current resolution [A]
MAX_QUANTUM_FLIPS = 1e-3  # at most this fraction of the currents one quantum off (>= 5 allowed)
WRENCH_ATOL = 1e-9  # ground-truth wrenches are float64 sums [N, N·m]


def regenerate(bag: str, folder: Path) -> tuple[Path, Path | None]:
    """Run the README's command of ``bag`` into ``folder``; return the bag and its sidecar."""
    args = readme_command(bag)
    args = [str(folder / a[len('bags/'):]) if a.startswith('bags/') else a for a in args]
    assert cli.main(args) == 0
    sidecar = Path(args[args.index('--payloads') + 1]) if '--payloads' in args else None
    return folder / bag, sidecar


def assert_same_values(fresh: Path, shipped: Path) -> None:
    """Assert two bags hold the same messages within the tolerances above."""
    with open_bag(fresh) as a, open_bag(shipped) as b:
        assert a.metadata is not None and b.metadata is not None
        assert a.metadata.custom_data == b.metadata.custom_data
        assert {t: i.count for t, i in a.topics.items()} == \
            {t: i.count for t, i in b.topics.items()}
        assert {t: i.msgtype for t, i in a.topics.items()} == \
            {t: i.msgtype for t, i in b.topics.items()}
        topics = list(a.topics)
    new, old = read_joint_states(fresh), read_joint_states(shipped)
    assert new.names == old.names
    np.testing.assert_array_equal(new.stamp_ns, old.stamp_ns)
    for name in ('position', 'velocity'):
        got, want = getattr(new, name), getattr(old, name)
        step = np.spacing(np.abs(want).astype(np.float32)).astype(np.float64)
        assert np.all(np.abs(got - want) <= FLOAT32_STEPS * step), name
    off = np.abs(new.effort - old.effort)
    flips = int(np.count_nonzero(off > 1e-6))
    assert np.all(off <= CURRENT_QUANTUM * (1 + 1e-3)), off.max()
    assert flips <= max(5, MAX_QUANTUM_FLIPS * off.size), flips
    for topic in topics[1:]:
        got, want = read_topic_arrays(fresh, topic), read_topic_arrays(shipped, topic)
        np.testing.assert_array_equal(got.log_time_ns, want.log_time_ns)
        if want.values.dtype.kind == 'f':
            np.testing.assert_allclose(got.values, want.values, rtol=0, atol=WRENCH_ATOL)
        else:  # command numbers and collision flags come from the program: exact
            np.testing.assert_array_equal(got.values, want.values)


@pytest.mark.parametrize('bag', ['paper_u_cycle_fast100', 'ident_torque_constants'])
def test_readme_command_regenerates_the_bag_values(bag: str, tmp_path: Path) -> None:
    """The README's command, run again on any CPU, writes the shipped bag's values."""
    fresh, sidecar = regenerate(bag, tmp_path)
    assert_same_values(fresh, BAGS / bag)
    if sidecar is not None:
        got = yaml.safe_load(sidecar.read_text(encoding='utf-8'))
        want = yaml.safe_load((BAGS / sidecar.name).read_text(encoding='utf-8'))
        assert got.keys() == want.keys() and len(got['segments']) == len(want['segments'])
        for a, b in zip(got['segments'], want['segments'], strict=True):
            assert a['mass'] == b['mass'] and a['com'] == pytest.approx(b['com'], abs=1e-12)
            assert (a['start'], a['end']) == pytest.approx((b['start'], b['end']), abs=1e-9)


def test_the_same_arrays_give_the_same_bytes(tmp_path: Path) -> None:
    """On one machine the writer is deterministic: the same command twice, the same bytes."""
    bag = 'ident_torque_constants'
    first, sidecar_a = regenerate(bag, tmp_path / 'a')
    second, sidecar_b = regenerate(bag, tmp_path / 'b')
    for name in (f'{bag}_0.mcap', 'metadata.yaml'):
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
    assert sidecar_a is not None and sidecar_b is not None
    assert sidecar_a.read_bytes() == sidecar_b.read_bytes()


def test_identification_bags_reproduce_the_shipped_parameters(tmp_path: Path) -> None:
    """The identify command on the shipped ident bags gives the shipped xarm6_mock.yaml again."""
    out = tmp_path / 'mock.yaml'
    code = cli.main(['identify', '--friction', str(BAGS / 'ident_friction'),
                     '--torque-constants', str(BAGS / 'ident_torque_constants'),
                     '--payloads', str(BAGS / 'ident_torque_constants_payloads.yaml'),
                     '--gravity', str(BAGS / 'ident_gravity'),
                     '--dynamics', str(BAGS / 'ident_dynamics'), '-o', str(out)])
    assert code == 0
    fresh = load_compensation(out)
    shipped = load_compensation(MOCK_IDENTIFIED)
    np.testing.assert_allclose(fresh.torque_constants, shipped.torque_constants, rtol=1e-7)
    for name in ('s', 'alpha', 'viscous'):
        np.testing.assert_allclose(getattr(fresh.friction, name),
                                   getattr(shipped.friction, name), rtol=1e-5)
    np.testing.assert_allclose(fresh.gravity_parameters, shipped.gravity_parameters,  # type: ignore[arg-type]
                               rtol=1e-6, atol=1e-9)
    assert fresh.dynamics is not None and shipped.dynamics is not None
    np.testing.assert_allclose(fresh.dynamics.parameters, shipped.dynamics.parameters,
                               rtol=1e-6, atol=1e-9)


# -- what analyze finds ------------------------------------------------------------------------
@pytest.mark.parametrize('bag', ['paper_u_cycle', 'collision_only'])
def test_the_link6_collisions_are_detected_without_false_alarms(bag: str) -> None:
    """Both 45.5 N presses of link6 are detected within 150 ms; nothing else is flagged."""
    data = findings(bag)
    assert data['detected'] == 2 and data['missed'] == 0
    assert data['false_alarms']['count'] == 0
    assert {e['ground_truth'] for e in data['events']} == {'collision'}
    for collision in data['collisions']:
        assert collision['peak_force_n'] == pytest.approx(45.5, abs=0.2)
        assert 0 < collision['delay_ms'] <= 150.0
        assert collision['force_at_detection_n'] < 20.0
    assert data['collision_free']['max_norm_nm'] < data['detector']['threshold_nm']


@pytest.mark.parametrize('bag', ['manipulation_only', 'free_motion'])
def test_no_alarm_without_collision_with_identified_parameters(bag: str) -> None:
    """The 42 N tool force (or no contact at all) is never flagged with identified parameters."""
    data = findings(bag)
    assert data['detector']['gravity'].startswith('identified')
    assert data['events'] == [] and data['collisions'] == []
    assert data['false_alarms']['count'] == 0


def test_the_fast_cycle_detects_but_needs_its_own_threshold() -> None:
    """At 100 mm/s all 4 collisions are detected, and the slow threshold gives false alarms."""
    data = findings('paper_u_cycle_fast100')
    assert data['detected'] == 4 and data['missed'] == 0
    assert data['false_alarms']['count'] > 10
    assert data['suggested_threshold']['threshold_nm'] > 2.0 * data['detector']['threshold_nm']


@pytest.mark.parametrize('bag', ['ident_friction', 'ident_torque_constants', 'ident_gravity'])
def test_identification_bags_have_no_collision(bag: str) -> None:
    """No collision in the truth; every event is a false alarm (payloads, far postures)."""
    data = findings(bag)
    assert data['collisions'] == [] and data['missed'] == 0
    assert data['false_alarms']['count'] == len(data['events'])
    assert data['false_alarms']['during_manipulation'] == 0
    if bag == 'ident_torque_constants':
        assert len(data['events']) >= 3 and data['degraded_samples'] > 0
    else:
        threshold = data['detector']['threshold_nm']
        assert data['collision_free']['max_norm_nm'] < 2.0 * threshold


def test_readme_expectations_match_the_findings() -> None:
    """The 'What to expect' table of bags/README.md states what analyze finds on every bag."""
    text = README.read_text(encoding='utf-8')
    rows = {m.group(1): m.group(2) for m in re.finditer(r'^\| `(\w+)` \| (\d+) \|', text,
                                                         re.MULTILINE)}
    assert set(rows) == set(MANIFEST)
    for bag, events in rows.items():
        assert int(events) == len(findings(bag)['events']), bag
    threshold = findings('paper_u_cycle')['detector']['threshold_nm']
    assert f'threshold {threshold:.3f} N·m' in text


def test_shipped_bags_json_is_serialisable() -> None:
    """Every summary is plain JSON (what analyze --json prints)."""
    for bag in MANIFEST:
        json.dumps(findings(bag))


def test_a_copied_bag_directory_still_reads(tmp_path: Path) -> None:
    """A bag copied elsewhere (as users do) reads the same joint states."""
    shutil.copytree(BAGS / 'paper_u_cycle_fast100', tmp_path / 'copy')
    a, b = read_joint_states(BAGS / 'paper_u_cycle_fast100'), read_joint_states(tmp_path / 'copy')
    assert np.array_equal(a.effort, b.effort) and np.array_equal(a.stamp_ns, b.stamp_ns)
