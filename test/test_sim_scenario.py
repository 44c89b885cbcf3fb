# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.sim.scenario: the one loader and its refusals."""

from __future__ import annotations

import copy
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from nullspace_collision.exceptions import ConfigError, UnknownName
from nullspace_collision.sim import (
    Simulator,
    load_scenario,
    parse_scenario,
    scenario_names,
    step_collision,
)
from nullspace_collision.sim.motion import CartesianLine, Dwell, JointMove, JointSine
from nullspace_collision.sim.scenario import _resolve, scenario_dir

EXPECTED = {
    'collision_only', 'free_motion', 'ident_friction', 'ident_gravity', 'ident_torque_constants',
    'manipulation_only', 'paper_u_cycle', 'paper_u_cycle_fast100', 'paper_u_cycle_fast250',
    'paper_u_cycle_fast500', 'pick_and_place', 'random_workspace', 'random_workspace_free',
    'step_collision',
}


@pytest.fixture(scope='module')
def paper() -> dict:
    """Return the paper_u_cycle mapping as written (no base)."""
    return yaml.safe_load((scenario_dir() / 'paper_u_cycle.yaml').read_text())


def write(tmp_path: Path, data: dict, name: str = 'bad.yaml') -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_every_shipped_scenario_is_listed_and_loads():
    """scenario_names() lists the shipped files and each one loads and has a closed cycle."""
    assert EXPECTED <= set(scenario_names())
    for name in scenario_names():
        sc = load_scenario(name)
        assert sc.name == name and sc.description and sc.cycle_duration > 0.0
        assert sc.rate_hz == 100.0


def test_paper_cycle_commands_follow_the_paper():
    """The U cycle runs commands 1..6 and back; No.1 presses link6, No.6 presses the TCP."""
    sc = load_scenario('paper_u_cycle')
    assert [seg.command for seg in sc.program] == [1, 2, 3, 4, 5, 6, 5, 4, 3, 2]
    assert all(isinstance(seg, CartesianLine) for seg in sc.program)
    kinds = {c.name: (c.kind, c.frame) for c in sc.contacts}
    assert kinds == {'tcp_on_gauge': ('manipulation', 'link_eef'),
                     'link6_on_gauge': ('collision', 'link6')}
    np.testing.assert_allclose(sc.program[-1].end, sc.program[0].start)
    assert sc.data['motion']['speed'] == 0.010


def test_a_scenario_extends_its_base():
    """manipulation_only is paper_u_cycle with waypoint 1 moved, nothing else."""
    base = _resolve(scenario_dir() / 'paper_u_cycle.yaml')
    variant = _resolve(scenario_dir() / 'manipulation_only.yaml')
    assert variant['motion']['waypoints'][1] != base['motion']['waypoints'][1]
    for key in (2, 3, 4, 5, 6):
        assert variant['motion']['waypoints'][key] == base['motion']['waypoints'][key]
    assert variant['gauges'] == base['gauges'] and variant['contacts'] == base['contacts']


def test_ident_scenarios_have_their_segment_kinds():
    """ident_friction oscillates each joint; ident_torque_constants rests with payloads."""
    friction = load_scenario('ident_friction')
    assert sorted(s.joint for s in friction.program if isinstance(s, JointSine)) == list(range(6))
    torque = load_scenario('ident_torque_constants')
    masses = [s.payload.mass for s in torque.program if isinstance(s, Dwell)]
    assert masses == [0.0, 1.0, 2.0] * 3
    gravity = load_scenario('ident_gravity')
    assert sum(isinstance(s, Dwell) for s in gravity.program) == 41


def test_unknown_scenario_lists_the_valid_names():
    """An unknown name raises UnknownName listing the shipped scenarios."""
    with pytest.raises(UnknownName, match='paper_u_cycle'):
        load_scenario('paper_u_cycel')


@pytest.mark.parametrize(('edit', 'key', 'words'), [
    (lambda d: d.update(colour='red'), 'colour', 'unknown key'),
    (lambda d: d['motion'].update(sped=0.01), 'motion.sped', 'unknown key'),
    (lambda d: d['gauges']['gauge'].update(position=[0.0, 0.42]), 'gauges.gauge.position',
     'list of 3 numbers'),
    (lambda d: d['motion'].update(q_seed=[0.0, 0.0, 0.0]), 'motion.q_seed', 'list of 6'),
    (lambda d: d['motion'].update(speed=10), 'motion.speed', 'm/s'),
    (lambda d: d['motion']['waypoints'].update({6: [0.0, 424.2, 250.0]}), 'motion.waypoints.6',
     '[-1.2, 1.2]'),  # millimetres for metres: beyond the chain's length
    (lambda d: d['motion']['waypoints'].update({6: [0.0, 0.78, 0.25]}), 'motion.waypoints.6',
     'singularities'),
    (lambda d: d['motion']['waypoints'].update({2: [0.0, 0.7, 0.7]}), 'motion.waypoints.2',
     'unreachable'),
    (lambda d: d['motion'].update(q_seed=[90.0, 0.0, -45.0, 0.0, 60.0, 90.0]), 'motion.q_seed',
     'joint limits exceeded'),
    (lambda d: d['motion'].update(sequence=[1, 2, 7]), 'motion.sequence[2]', 'waypoint'),
    (lambda d: d['contacts'][1].update(link='link7'), 'contacts[1].link', 'link moved'),
    (lambda d: d['contacts'][0].update(link='link6'), 'contacts[0].link', 'at the TCP'),
    (lambda d: d['contacts'][1].update(gauge='gauge2'), 'contacts[1].gauge', 'one of: gauge'),
    (lambda d: d['gauges']['gauge'].update(stiffness=10), 'gauges.gauge.stiffness', 'N/m'),
    (lambda d: d['gauges']['gauge'].update(axis=[0.0, 2.0, 0.0]), 'gauges.gauge.axis',
     '[-1, 1]'),
    (lambda d: d.update(rate_hz=300), 'rate_hz', 'whole number of nanoseconds'),
    (lambda d: d.update(truth={'tool_mass': -1.0}), 'truth.tool_mass', 'kg'),
    (lambda d: d.update(truth={'torque_constants': [1.0, 2.0]}), 'truth.torque_constants',
     'list of 6'),
    (lambda d: d.update(noise={'current_sd': 0.1}), 'noise.current_sd', 'unknown key'),
    (lambda d: d['motion'].pop('speed'), 'motion.speed', 'missing'),
])
def test_loader_rejects_bad_files_naming_the_key(tmp_path, paper, edit, key, words):
    """Each malformed file raises ConfigError naming the file, the key and what was wrong."""
    data = copy.deepcopy(paper)
    edit(data)
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message and key in message and words in message, message


def test_loader_rejects_a_sine_beyond_the_joint_limits(tmp_path):
    """A joint oscillation whose centre +- amplitude leaves the limits is refused."""
    data = _resolve(scenario_dir() / 'ident_friction.yaml')
    data['motion']['segments'][2]['amplitude'] = 1.0  # joint3 at -0.7 + 1.0 > 0.192 rad
    with pytest.raises(ConfigError, match=r'motion.segments\[2\].amplitude.*joint limits'):
        load_scenario(write(tmp_path, data))


def test_loader_rejects_a_posture_below_the_base_plane(tmp_path):
    """A posture that puts the TCP near the floor is refused with its key."""
    data = _resolve(scenario_dir() / 'ident_torque_constants.yaml')
    data['motion']['postures'][0] = {'q': [0.0, 2.0, -1.0, 0.0, 0.5, 0.0]}  # TCP at z < 0
    with pytest.raises(ConfigError, match=r'motion.postures\[0\].*above the base plane'):
        load_scenario(write(tmp_path, data))


def test_loader_rejects_a_base_that_does_not_exist(tmp_path):
    """base: naming no scenario is refused, listing the valid ones."""
    path = write(tmp_path, {'base': 'paper_u_cycel', 'description': 'x'})
    with pytest.raises(ConfigError, match='base.*paper_u_cycle'):
        load_scenario(path)


def test_loader_rejects_a_file_that_is_not_a_mapping(tmp_path):
    """A YAML list or broken YAML is a ConfigError, not a traceback."""
    path = tmp_path / 'list.yaml'
    path.write_text('- 1\n- 2\n')
    with pytest.raises(ConfigError, match='mapping'):
        load_scenario(path)
    path.write_text('motion: [\n')
    with pytest.raises(ConfigError, match='YAML'):
        load_scenario(path)


def test_step_collision_builds_a_checked_variant():
    """step_collision() keeps the base's motion and puts one step at the given link."""
    sc = step_collision('link4', [0.0, 0.0, 0.05], [0.0, 0.0, 20.0], 2.0, 1.0)
    assert [c.name for c in sc.contacts] == ['step_link4']
    contact = sc.contacts[0]
    assert (contact.frame, contact.start, contact.duration) == ('link4', 2.0, 1.0)
    with pytest.raises(ConfigError, match='contacts'):
        step_collision('link9', [0.0, 0.0, 0.0], [0.0, 0.0, 20.0], 2.0)
    with pytest.raises(ConfigError, match='start'):
        step_collision('link4', [0.0, 0.0, 0.0], [0.0, 0.0, 20.0], 1e4)


@pytest.mark.parametrize('time', [0.7, 3.4, 8.3, 11.9])
def test_step_collision_hits_link6_during_a_fast_pick_and_place_move(time):
    """A 20 N step on link6 while the arm moves at over 1 rad/s, flagged exactly in its window.

    Its torque is J^T f on top of the motion's, within the effort limits (the simulator
    checks them).
    """
    force = np.array([0.0, 0.0, -20.0])
    sc = step_collision('link6', [0.0, 0.0, 0.02], force, time, 0.3, scenario='pick_and_place')
    assert [c.name for c in sc.contacts] == ['step_link6']
    sim = Simulator(sc, noise=False)
    run = sim.run(sc.cycle_duration)
    window = (run.t >= time) & (run.t < time + 0.3)
    assert np.array_equal(run.collision, window) and not run.manipulation.any()
    assert np.abs(run.dq_true[window]).max() > 1.0
    parts = sim.true_torque_parts()
    jac = sim.truth.model.point_jacobian(run.q_true[window], 'link6', [0.0, 0.0, 0.02])
    np.testing.assert_allclose(parts['contacts'][window], jac[:, :3].transpose(0, 2, 1) @ force,
                               atol=1e-9)
    assert np.all(parts['contacts'][~window] == 0.0)


def test_a_ramped_contact_is_one_raised_cosine_pulse():
    """Ramp turns a prescribed force into one pulse; it needs a duration it fits in twice."""
    sc = load_scenario('pick_and_place')
    (press,) = sc.contacts
    assert press.kind == 'manipulation' and press.frame == 'link_eef'
    (pulse,) = press.pulses
    assert (pulse.start, pulse.duration, pulse.ramp) == (4.25, 3.0, 0.75)
    np.testing.assert_array_equal(pulse.force, [0.0, 40.0, 0.0])
    data = copy.deepcopy(dict(sc.data))
    data['contacts'][0].pop('duration')
    with pytest.raises(ConfigError, match='contacts.0..ramp.*only with a duration'):
        parse_scenario(data)
    data['contacts'][0].update(duration=1.0, ramp=0.6)
    with pytest.raises(ConfigError, match=r'contacts\[0\]\.ramp.*half the duration'):
        parse_scenario(data)


def test_pick_and_place_moves_fast_and_presses_along_y_at_rest():
    """Joint moves at 1.5-2 rad/s and 5-10 rad/s^2; the 40 N press acts while the arm rests."""
    sim = Simulator('pick_and_place', noise=False)
    run = sim.run(sim.scenario.cycle_duration)
    speed, accel = np.abs(run.dq_true).max(), np.abs(run.ddq_true).max()
    assert 1.5 <= speed <= 2.0 and 5.0 <= accel <= 10.0
    press = run.manipulation
    assert np.all(run.dq_true[press] == 0.0)
    force = run.manipulation_wrench[press]
    assert np.abs(force[:, [0, 2, 3, 4, 5]]).max() == 0.0
    assert force[:, 1].max() == pytest.approx(40.0, abs=1e-9)
    rising = np.diff(force[:, 1])[: int(0.75 * sim.rate_hz) - 1]
    assert np.all(rising > 0.0)  # ramped, not a step
    assert np.all(np.abs(run.tau) <= sim.truth.model.effort_limit)


LEAVES = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                   st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5),
                   st.lists(st.floats(-2.0, 2.0), max_size=7))


def _paths(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _paths(value, (*prefix, i))
    yield prefix


@pytest.mark.parametrize('name', ['paper_u_cycle', 'ident_friction', 'ident_torque_constants',
                                  'step_collision'])
@settings(max_examples=25, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture], derandomize=True)
@given(data=st.data())
def test_any_corrupted_value_is_accepted_or_a_config_error(name, data):
    """Replacing any value of a good file with junk gives a Scenario or a ConfigError."""
    doc = _resolve(scenario_dir() / f'{name}.yaml')
    paths = [p for p in _paths(doc) if p]
    path = data.draw(st.sampled_from(paths))
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = data.draw(LEAVES)
    try:
        parse_scenario(doc, source='fuzz.yaml')
    except ConfigError as err:
        assert 'fuzz.yaml' in str(err)


# -- random_workspace: seeded pushes and postures near singularities ------------------------
@pytest.fixture(scope='module')
def workspace() -> dict:
    """Return the random_workspace mapping, shortened to 30 postures and 12 events."""
    data = copy.deepcopy(dict(load_scenario('random_workspace').data))
    data['motion']['random']['count'] = 30
    data['pushes']['count'] = 10
    data['pushes']['press']['count'] = 2
    return data


def pulses_of(sc) -> list[tuple]:
    return [(c.name, p.start, p.duration, p.ramp, tuple(p.offset), tuple(p.force))
            for c in sc.contacts for p in c.pulses]


def test_pushes_are_seeded(workspace):
    """The same description draws the same pushes; another seed draws other ones."""
    a = parse_scenario(workspace)
    b = parse_scenario(copy.deepcopy(workspace))
    assert pulses_of(a) == pulses_of(b) and len(pulses_of(a)) == 12
    other = copy.deepcopy(workspace)
    other['pushes']['seed'] += 1
    assert pulses_of(parse_scenario(other)) != pulses_of(a)
    moved = copy.deepcopy(workspace)
    moved['motion']['random']['seed'] += 1
    ends = [[s.q_end.tolist() for s in sc.program if isinstance(s, JointMove)]
            for sc in (a, parse_scenario(moved))]
    assert ends[0] != ends[1]


def test_pushes_are_collisions_on_the_listed_links_within_the_ranges(workspace):
    """Every push is a collision on a listed link, force and duration in range, on its capsule."""
    sc = parse_scenario(workspace)
    spec = workspace['pushes']
    links = spec['links']
    pushes = [c for c in sc.contacts if c.kind == 'collision']
    assert {c.frame for c in pushes} <= set(links) and sum(len(c.pulses) for c in pushes) == 10
    for c in pushes:
        assert c.name == f'push_{c.frame}'
        capsule = links[c.frame]
        a, b = np.array(capsule['from']), np.array(capsule['to'])
        for p in c.pulses:
            assert spec['force'][0] <= np.linalg.norm(p.force) <= spec['force'][1]
            assert spec['duration'][0] <= p.duration <= spec['duration'][1]
            assert 0.0 < p.ramp <= min(spec['ramp'][1], p.duration / 2)
            s = np.clip((p.offset - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
            distance = np.linalg.norm(p.offset - (a + s * (b - a)))
            assert distance == pytest.approx(capsule['radius'], abs=1e-9)
    (press,) = [c for c in sc.contacts if c.kind == 'manipulation']
    assert press.name == 'tool_press' and press.frame == 'link_eef' and len(press.pulses) == 2
    for p in press.pulses:
        unit = p.force / np.linalg.norm(p.force)
        np.testing.assert_allclose(unit, spec['press']['direction'], atol=1e-12)
    events = sorted((p.start, p.start + p.duration) for c in sc.contacts for p in c.pulses)
    assert all(end + 1.0 <= start for (_, end), (start, _) in zip(events[:-1], events[1:],
                                                                 strict=True))
    assert events[-1][1] <= sc.cycle_duration


def test_near_draws_visit_the_singular_joint_values(workspace):
    """near: that fraction of the drawn postures has joint5 within 0.1 rad of 0."""
    sc = parse_scenario(workspace)
    ends = np.array([seg.q_end for seg in sc.program if isinstance(seg, JointMove)])
    close = np.abs(ends[:, 4]) <= 0.1
    assert 3 <= close.sum() <= 20
    plain = copy.deepcopy(workspace)
    del plain['motion']['random']['near']
    ends = np.array([seg.q_end for seg in parse_scenario(plain).program
                     if isinstance(seg, JointMove)])
    assert np.sum(np.abs(ends[:, 4]) <= 0.1) < close.sum()


@pytest.mark.parametrize(('path', 'value', 'match'), [
    (('pushes', 'force'), [60.0, 10.0], r'pushes.force.*lowest <= highest'),
    (('pushes', 'links'), {'link9': {'from': [0, 0, 0], 'to': [0, 0, 0.1], 'radius': 0.05}},
     r'pushes.links.link9.*moved by a joint'),
    (('pushes', 'count'), 1000, r'pushes.count.*at most'),
    (('pushes', 'press', 'direction'), [0.0, 0.0, -2.0], r'pushes.press.direction'),
    (('motion', 'random', 'near'), [{'joint': 'joint5', 'value': 5.0, 'spread': 0.1,
                                     'fraction': 0.5}], r'motion.random.near\[0\].value'),
])
def test_bad_push_descriptions_are_refused_by_key(workspace, path, value, match):
    """A malformed or impossible pushes description names the key and the value."""
    data = copy.deepcopy(workspace)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=match):
        parse_scenario(data)


def test_the_free_variant_has_no_contact_and_other_postures():
    """random_workspace_free: the same motion settings, another seed, no pushes or presses."""
    free, pushed = load_scenario('random_workspace_free'), load_scenario('random_workspace')
    assert free.contacts == ()
    assert free.data['motion']['joint_speed'] == pushed.data['motion']['joint_speed']
    assert free.data['motion']['random']['seed'] != pushed.data['motion']['random']['seed']
    assert 300.0 <= free.cycle_duration and 360.0 <= pushed.cycle_duration


def test_pushes_beyond_the_torque_limits_are_refused(workspace):
    """A 500 N tool press cannot be drawn within the joint torque limits: refused by key."""
    data = copy.deepcopy(workspace)
    data['pushes']['press']['force'] = [500.0, 500.0]
    with pytest.raises(ConfigError, match=r'pushes.press.force.*joint torque limits'):
        parse_scenario(data)


def test_drawn_events_keep_the_torque_within_the_margin():
    """Along random_workspace the true joint torque stays within 95 % of the URDF limits."""
    sim = Simulator('random_workspace', noise=False)
    tau = sim.true_torque_parts()['total']
    assert np.all(np.abs(tau) <= 0.95 * sim.truth.model.effort_limit + 1e-9)
