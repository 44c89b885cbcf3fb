# SPDX-License-Identifier: BSD-3-Clause
"""Tests of nullspace_collision.sim.simulator: torque balance, contacts, noise, determinism."""

from __future__ import annotations

import copy
from functools import cache
from itertools import islice

import numpy as np
import pytest

from nullspace_collision.core.compensation import TorqueEstimator
from nullspace_collision.core.nullspace import null_space_torque
from nullspace_collision.exceptions import ConfigError, InvalidValue
from nullspace_collision.sim import (
    EPOCH_NS,
    SimRun,
    Simulator,
    load_nominal,
    load_scenario,
    parse_scenario,
    scenario_names,
    step_collision,
)

#: The paper's limited task space: the tool presses along base y.
V_Y = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]]).T


@cache
def exact(name: str, delay: float | None = None) -> tuple[Simulator, SimRun]:
    """Return a noise-free simulator of ``name`` and its default run (cached per module).

    ``delay`` replaces the truth's ``current_delay`` (0: the current reports the torque of
    the same instant, so torque balances hold sample by sample).
    """
    scenario = load_scenario(name)
    if delay is not None:
        data = copy.deepcopy(dict(scenario.data))
        data['truth'] = {**(data.get('truth') or {}), 'current_delay': delay}
        scenario = parse_scenario(data, source=scenario.source, name=scenario.name)
    sim = Simulator(scenario, noise=False)
    return sim, sim.run()


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Return whether two arrays are identical (NaN equal to NaN for floats)."""
    a, b = np.asarray(a), np.asarray(b)
    return np.array_equal(a, b, equal_nan=a.dtype.kind == 'f')


def true_external_torque(sim: Simulator, run: SimRun) -> np.ndarray:
    """Return the torque left after removing everything but contacts with TRUE parameters."""
    truth = sim.truth
    estimator = TorqueEstimator(truth.model, torque_constants=truth.torque_constants,
                                gravity='urdf', friction=truth.friction)
    tau_ext = estimator.estimate(run.q, run.dq, run.effort)
    model = truth.model
    inertial = (model.inverse_dynamics(run.q_true, run.dq_true, run.ddq_true)
                - model.gravity(run.q_true))
    return tau_ext - inertial


def null_space_norm(sim: Simulator, run: SimRun, tau: np.ndarray) -> np.ndarray:
    """Return ||tau_n|| per sample for the paper's v = [0, 1, 0, 0, 0, 0]."""
    jac = sim.truth.model.jacobian(run.q)
    return np.linalg.norm(null_space_torque(jac, tau, V_Y), axis=-1)


def test_manipulation_only_has_zero_null_space_torque_with_true_parameters():
    """With the true parameters and no noise, a TCP force along v leaves tau_n = 0 (1e-9)."""
    sim, run = exact('manipulation_only', delay=0.0)
    assert run.manipulation.any() and not run.collision.any()
    norm = null_space_norm(sim, run, true_external_torque(sim, run))
    assert norm.max() < 1e-9


def test_collision_run_has_null_space_torque_only_while_touching():
    """A link6 collision gives ||tau_n|| of newtons-metres; the rest of the run stays 0."""
    sim, run = exact('collision_only', delay=0.0)
    norm = null_space_norm(sim, run, true_external_torque(sim, run))
    assert run.collision.any()
    assert norm[run.collision].max() > 5.0
    assert norm[~run.collision].max() < 1e-9


def test_external_torque_is_exactly_the_contact_wrenches():
    """tau_ext = J_tcp^T W_manip + J_c^T W_coll, from the run's own wrenches and points."""
    sim, run = exact('paper_u_cycle', delay=0.0)
    model = sim.truth.model
    tau_ext = true_external_torque(sim, run)
    expected = np.einsum('kij,ki->kj', model.jacobian(run.q_true), run.manipulation_wrench)
    for k in np.flatnonzero(run.collision):
        pose = model.frame_pose(run.q_true[k], run.contact_link[k])
        offset = pose[:3, :3].T @ (run.contact_point[k] - pose[:3, 3])
        jac = model.point_jacobian(run.q_true[k], run.contact_link[k], offset)
        expected[k] += jac.T @ run.collision_wrench[k]
    np.testing.assert_allclose(tau_ext, expected, atol=1e-9)


def test_gauge_force_is_stiffness_times_penetration_of_the_path():
    """Each gauge force equals k times the contact point's penetration along the gauge axis."""
    sim, run = exact('paper_u_cycle')
    sc = sim.scenario
    for c, contact in enumerate(sc.contacts):
        gauge = contact.gauge
        points = sim.truth.model.frame_pose(run.q_true, contact.frame, contact.offset)[:, :3, 3]
        depth = np.clip((points - gauge.position) @ gauge.axis, 0.0, None)
        lateral = np.linalg.norm(points - gauge.position - depth[:, None] * gauge.axis, axis=1)
        depth[lateral > gauge.radius] = 0.0
        np.testing.assert_allclose(run.contact_forces[:, c], gauge.stiffness * depth[:, None]
                                   * gauge.axis, atol=1e-9)


@pytest.mark.parametrize('name', ['paper_u_cycle', 'paper_u_cycle_fast100'])
def test_peak_force_follows_from_stiffness_and_waypoint(name):
    """The peak is k x the deepest waypoint penetration, short by at most k a dt^2 / 2."""
    sim, run = exact(name)
    sc = sim.scenario
    accel = sc.data['motion']['acceleration']
    slack = sc.contacts[0].gauge.stiffness * 0.5 * accel / sim.rate_hz**2 + 1e-9
    model = sim.truth.model
    peaks = run.contact_peak()
    for contact, pressed in ((sc.contacts[0], 6), (sc.contacts[1], 1)):
        # the posture at the pressed waypoint: where the segment leaving it starts
        q = next(seg.q_start for seg in sc.program
                 if np.array_equal(seg.start, sc.waypoints[pressed]))
        point = model.frame_pose(q, contact.frame, contact.offset)[:3, 3]
        gauge = contact.gauge
        expected = gauge.stiffness * (point - gauge.position) @ gauge.axis
        assert expected - slack <= peaks[contact.name] <= expected + 1e-9
    assert peaks['tcp_on_gauge'] == pytest.approx(42.0, abs=0.5)
    assert peaks['link6_on_gauge'] == pytest.approx(45.5, abs=0.5)


def test_force_ramps_at_stiffness_times_speed():
    """While the TCP presses at 10 mm/s the gauge force grows by k v dt per sample."""
    sim, run = exact('paper_u_cycle')
    force = np.linalg.norm(run.contact_forces[:, 0], axis=1)
    rising = np.diff(force)[(force[:-1] > 1.0) & (np.diff(force) > 0.0)]
    k, v = sim.scenario.contacts[0].gauge.stiffness, sim.scenario.data['motion']['speed']
    assert np.median(rising) == pytest.approx(k * v / sim.rate_hz, rel=1e-6)


@pytest.mark.parametrize('name', scenario_names())
def test_every_scenario_respects_joint_limits_and_reaches_its_path(name):
    """Along every scenario q stays within the limits, dq within the speed limits, no jumps."""
    sim = Simulator(name, noise=False)
    run = sim.run(sim.scenario.cycle_duration)
    model = sim.truth.model
    assert np.all(run.q_true >= model.lower) and np.all(run.q_true <= model.upper)
    assert np.all(np.abs(run.dq_true) <= model.velocity_limit)
    steps = np.abs(np.diff(run.q_true, axis=0))
    assert np.all(steps <= model.velocity_limit / sim.rate_hz + 1e-9)
    if sim.scenario.waypoints:
        pose = model.tcp_pose(run.q_true[::7])
        rotation = sim.scenario.program[0].rotation
        np.testing.assert_allclose(pose[:, :3, :3], np.broadcast_to(rotation, pose[:, :3, :3]
                                                                    .shape), atol=1e-9)


def test_cartesian_scenarios_follow_straight_lines_between_waypoints():
    """In the U cycle the TCP lies on the segment from the previous to the target waypoint."""
    sim, run = exact('paper_u_cycle')
    tcp = sim.truth.model.tcp_pose(run.q_true)[:, :3, 3]
    t = (np.arange(len(run)) % sim.cycle_samples) / sim.rate_hz  # time within the cycle
    starts = np.concatenate([[0.0], np.cumsum([s.duration for s in sim.scenario.program])])
    for i, seg in enumerate(sim.scenario.program):
        rows = (t >= starts[i]) & (t < starts[i + 1])
        rel = tcp[rows] - seg.start
        axis = (seg.end - seg.start) / np.linalg.norm(seg.end - seg.start)
        along = rel @ axis
        np.testing.assert_allclose(rel, along[:, None] * axis, atol=1e-9)
        assert along.min() >= -1e-9 and along.max() <= np.linalg.norm(seg.end - seg.start) + 1e-9


def test_same_seed_gives_identical_arrays():
    """Two simulators with the same seed produce bit-identical runs."""
    a = Simulator('paper_u_cycle_fast250', seed=3).run()
    b = Simulator('paper_u_cycle_fast250', seed=3).run()
    for name in SimRun.array_fields():
        assert same(getattr(a, name), getattr(b, name)), name


def test_different_seed_gives_different_noise_same_truth():
    """Another seed changes the reported signals and none of the ground truth."""
    a = Simulator('paper_u_cycle_fast250', seed=1).run()
    b = Simulator('paper_u_cycle_fast250', seed=2).run()
    for name in ('q', 'dq', 'effort'):
        assert not np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ('tau', 'q_true', 'dq_true', 'collision_wrench', 'manipulation_wrench'):
        assert same(getattr(a, name), getattr(b, name)), name


def test_each_cycle_gets_fresh_noise():
    """The noise of the second cycle is not a copy of the first's."""
    sim = Simulator('paper_u_cycle_fast250')
    run = sim.run(2 * sim.cycle_samples / sim.rate_hz)
    n = sim.cycle_samples
    assert np.array_equal(run.q_true[:n], run.q_true[n:])
    assert not np.array_equal(run.q[:n], run.q[n:])


def test_stream_gives_the_same_samples_as_run():
    """stream() yields run()'s values sample by sample, across a cycle boundary."""
    sim = Simulator('paper_u_cycle_fast250', seed=5)
    count = sim.cycle_samples + 40
    run = sim.run(count / sim.rate_hz)
    for k, sample in enumerate(islice(sim.stream(), count)):
        expected = run.sample(k)
        for name in SimRun.array_fields():
            assert same(getattr(sample, name), getattr(expected, name)), (k, name)


def test_stream_stops_after_the_cycles_unless_looping():
    """Without loop the stream ends after `cycles`; with loop=True it goes on."""
    sim = Simulator('ident_torque_constants', noise=False, rate_hz=10)
    finite = sum(1 for _ in sim.stream(loop=False))
    assert finite == sim.scenario.cycles * sim.cycle_samples
    longer = list(islice(sim.stream(loop=True), finite + 5))
    assert len(longer) == finite + 5 and longer[-1].cycle == sim.scenario.cycles


def test_stamps_start_at_the_epoch_and_follow_the_rate():
    """Stamps are int64 ns from EPOCH_NS with a period of 1e9 / rate; t = k / rate."""
    for rate in (100, 250):
        run = Simulator('paper_u_cycle_fast250', rate_hz=rate).run(1.0)
        assert run.stamp_ns.dtype == np.int64 and run.stamp_ns[0] == EPOCH_NS
        assert np.all(np.diff(run.stamp_ns) == 10**9 // rate)
        assert len(run) == rate
        np.testing.assert_allclose(run.t, np.arange(rate) / rate)


def test_rejects_a_rate_without_a_whole_nanosecond_period():
    """A sample rate like 300 Hz (3333333.3 ns) or 0 Hz is refused."""
    for rate in (300, 0, -100, 5000):
        with pytest.raises(InvalidValue, match='rate_hz'):
            Simulator('free_motion', rate_hz=rate)


@pytest.mark.parametrize(('field', 'kwargs', 'run_for'), [
    ('seed', {'seed': True}, None), ('seed', {'seed': -1}, None), ('seed', {'seed': 1.5}, None),
    ('duration', {}, True), ('duration', {}, float('nan')), ('duration', {}, 0.0),
])
def test_rejects_a_seed_or_duration_that_is_not_one(field, kwargs, run_for):
    """A bool is not a seed or a duration, nor is a negative, fractional or NaN value."""
    with pytest.raises(InvalidValue, match=field):
        Simulator('free_motion', **kwargs).run(run_for)


def test_noise_levels_and_quantisation_are_as_documented():
    """Current noise has the truth's std, currents come in whole mA, q and dq noise as set."""
    sim = Simulator('paper_u_cycle', seed=11)
    run = sim.run()
    levels = sim.truth.noise
    error = run.effort - run.tau / sim.truth.torque_constants
    assert error.std() == pytest.approx(levels.current_std, rel=0.05)
    np.testing.assert_allclose(run.effort * 1000.0, np.round(run.effort * 1000.0), atol=1e-3)
    assert (run.q - run.q_true).std() == pytest.approx(levels.position_std, rel=0.05)
    assert (run.dq - run.dq_true).std() == pytest.approx(levels.velocity_std, rel=0.05)
    assert np.array_equal(run.effort, run.effort.astype(np.float32).astype(np.float64))


def test_noise_off_reports_the_exact_signals():
    """noise=False and no delay: the driver reports q_true, dq_true and tau / K_tau,true."""
    sim, run = exact('paper_u_cycle', delay=0.0)
    assert np.array_equal(run.q, run.q_true) and np.array_equal(run.dq, run.dq_true)
    np.testing.assert_array_equal(run.effort, run.tau / sim.truth.torque_constants)


@pytest.mark.parametrize('name', ['paper_u_cycle_fast250', 'ident_friction'])
def test_the_current_lags_the_torque_by_the_delay(name):
    """At 500 Hz the default 2 ms delay is one sample: current[k] = tau[k - 1] / K_tau.

    Sample 0 reports the end of the closed cycle (the cycle repeats).
    """
    sim = Simulator(name, noise=False, rate_hz=500.0)
    assert sim.truth.current_delay == pytest.approx(0.002)
    run = sim.run()
    size = sim.cycle_samples
    current, tau = run.effort[:size], run.tau[:size]
    np.testing.assert_allclose(current * sim.truth.torque_constants,
                               np.roll(tau, 1, axis=0), rtol=0, atol=1e-9)
    assert np.abs(np.diff(tau, axis=0)).max() > 0.01  # the lag is visible


def test_samples_carry_the_run_fields():
    """run.sample(k) has scalars for the per-sample scalars and rows for the arrays."""
    _, run = exact('paper_u_cycle')
    k = int(np.flatnonzero(run.collision)[0])
    sample = run.sample(k)
    assert sample.collision is True and sample.contact_link == 'link6'
    assert sample.stamp_ns == int(run.stamp_ns[k]) and isinstance(sample.command, int)
    np.testing.assert_array_equal(sample.collision_wrench, run.collision_wrench[k])
    assert run.sample(0).contact_link == '' and np.all(np.isnan(run.sample(0).contact_point))


def test_run_arrays_are_read_only():
    """A SimRun's arrays cannot be modified in place."""
    _, run = exact('paper_u_cycle')
    with pytest.raises(ValueError):
        run.q[0, 0] = 1.0


def test_step_collision_acts_exactly_in_its_window():
    """step_collision(link, point, force, time, duration) flags collision in [t, t + d)."""
    sc = step_collision('link3', [0.04, 0.17, 0.0], [0.0, 0.0, 30.0], 3.0, 0.5)
    run = Simulator(sc, noise=False).run(6.0)
    window = (run.t >= 3.0) & (run.t < 3.5)
    assert np.array_equal(run.collision, window)
    assert set(run.contact_link[run.collision]) == {'link3'}
    np.testing.assert_allclose(run.collision_wrench[window, :3],
                               np.tile([0.0, 0.0, 30.0], (np.count_nonzero(window), 1)))


def test_step_collision_scenario_has_a_step_and_an_impulse():
    """The shipped step_collision has a 2 s forearm step at 5 s and a 50 ms impulse at 15 s."""
    _, run = exact('step_collision')
    on = run.t[run.collision]
    assert on.min() == pytest.approx(5.0) and on.max() == pytest.approx(15.04)
    assert np.count_nonzero(run.collision) == 200 + 5


def test_too_large_a_force_is_refused_at_the_effort_limit():
    """A force that needs more than a joint's effort limit raises ConfigError naming it."""
    sc = step_collision('link6', [0.0, 0.0, 0.0], [0.0, 500.0, 0.0], 1.0)
    with pytest.raises(ConfigError, match='joint torque of joint.*beyond its limit'):
        Simulator(sc)


def test_payload_changes_the_currents_by_its_gravity_torque():
    """In ident_torque_constants a 1 kg payload adds J_p^T [0, 0, m g] / K_tau to the current."""
    sim, run = exact('ident_torque_constants')
    model = sim.truth.model
    mass = run.payload_mass
    one = np.flatnonzero(mass == 1.0)[len(np.flatnonzero(mass == 1.0)) // 2]
    rest = np.flatnonzero((mass == 0.0) & np.all(run.q_true == run.q_true[one], axis=1)
                          & np.all(run.dq_true == 0.0, axis=1))
    jac = model.point_jacobian(run.q_true[one], 'link_eef', run.payload_com[one])
    load = jac[:3].T @ np.array([0.0, 0.0, 9.80665])
    np.testing.assert_allclose(run.effort[one] - run.effort[rest[len(rest) // 2]],
                               load / sim.truth.torque_constants, atol=1e-9)


def test_friction_excitation_sweeps_each_joint():
    """In ident_friction joint k oscillates alone, up to 2 pi A / T = 0.39 rad/s."""
    sim, run = exact('ident_friction')
    starts = np.cumsum([0.0] + [seg.duration for seg in sim.scenario.program])
    sines = [(i, seg) for i, seg in enumerate(sim.scenario.program) if hasattr(seg, 'period')]
    assert [seg.joint for _, seg in sines] == list(range(6))
    for i, seg in sines:
        rows = (run.t >= starts[i]) & (run.t < starts[i + 1])
        moving = np.abs(run.dq_true[rows]).max(axis=0)
        assert moving[seg.joint] == pytest.approx(2 * np.pi * 0.5 / 8.0, rel=1e-3)
        assert np.all(np.delete(moving, seg.joint) == 0.0)
        assert np.all(run.command[rows] == seg.joint + 1)


def test_identification_visibly_matters_on_the_paper_cycle():
    """Collision-free max ||tau_n||: several N·m with nominal, about 1.5 N·m with true values."""
    sim = Simulator('paper_u_cycle', seed=0)
    run = sim.run()
    nominal = load_nominal()
    model = nominal.model()
    free = ~run.collision
    tau_nominal = nominal.estimator(model).estimate(run.q, run.dq, run.effort)
    truth = sim.truth
    tau_true = TorqueEstimator(truth.model, torque_constants=truth.torque_constants,
                               friction=truth.friction).estimate(run.q, run.dq, run.effort)
    jac = model.jacobian(run.q)
    with_nominal = np.linalg.norm(null_space_torque(jac, tau_nominal, V_Y), axis=1)[free]
    with_true = np.linalg.norm(null_space_torque(jac, tau_true, V_Y), axis=1)[free]
    assert with_nominal.max() > 4.0
    assert with_true.max() < 2.5
    assert with_nominal.max() > 3.0 * with_true.max()


def test_fast_variant_only_changes_the_speed():
    """paper_u_cycle_fast100 has the U cycle's waypoints and ten times its speed."""
    slow, fast = load_scenario('paper_u_cycle'), load_scenario('paper_u_cycle_fast100')
    assert slow.waypoints.keys() == fast.waypoints.keys()
    for key in slow.waypoints:
        np.testing.assert_array_equal(slow.waypoints[key], fast.waypoints[key])
    assert fast.data['motion']['speed'] == pytest.approx(10 * slow.data['motion']['speed'])
    assert fast.cycle_duration < slow.cycle_duration / 5


def test_random_workspace_pushes_are_collisions_and_the_motion_nears_singularities():
    """Ground truth flags each push as a collision on its link; sigma_min(J) gets small."""
    sim, run = exact('random_workspace')
    model = sim.truth.model
    sigma = np.linalg.svd(model.jacobian(run.q_true[::5]), compute_uv=False)[:, -1]
    assert sigma.min() < 1e-3 and np.mean(sigma < 0.01) > 0.02
    assert np.abs(run.dq_true).max() == pytest.approx(1.0, abs=1e-9)
    t = run.t
    for contact in sim.scenario.contacts:
        for p in contact.pulses:
            inside = (t > p.start + 0.02) & (t < p.end - 0.02)
            column = run.contact_names.index(contact.name)
            force = np.linalg.norm(run.contact_forces[inside, column], axis=1)
            assert force.max() == pytest.approx(np.linalg.norm(p.force), rel=0.02)
            if contact.kind == 'collision':
                assert run.collision[inside].all() and not run.manipulation[inside].any()
                assert set(run.contact_link[inside]) == {contact.frame}
            else:
                assert run.manipulation[inside].all() and not run.collision[inside].any()
    pushes = sum(len(c.pulses) for c in sim.scenario.contacts if c.kind == 'collision')
    starts = np.flatnonzero(np.diff(run.collision.astype(int)) == 1)
    assert pushes == 100 and len(starts) + int(run.collision[0]) == pushes
