# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision simulate``: run a scenario on the simulated xArm 6, summarise, plot.

Prints the duration, the sample count, the largest force of each contact, the commands run
and the largest null-space torque norm with nominal and with true parameters; ``--json``
prints the same as one JSON object; ``--plot out.png`` draws the joint positions, motor
currents, contact forces and command numbers.

``--bag OUT`` records the run as a rosbag2 MCAP bag with the topics the ``mock_xarm`` node
publishes (node ``mock_xarm`` in the root namespace, stamps from the simulator's epoch, log
time = stamp), so the offline tools read it as they read a recording of the mock:

- ``/joint_states`` (sensor_msgs/JointState; position [rad], velocity [rad/s], effort =
  motor current [A], ``frame_id`` ``joint-state data``);
- ``/mock_xarm/command_number`` (std_msgs/Int32);
- ``/mock_xarm/ground_truth/collision`` (std_msgs/Bool);
- ``/mock_xarm/ground_truth/manipulation_wrench`` and ``.../collision_wrench``
  (geometry_msgs/WrenchStamped, ``frame_id`` ``link_base``, the sample's stamp).

One message of each per sample, in the mock's publishing order. The bag writer is
deterministic, so on one machine the same scenario, seed and rate give the same bytes; on
another CPU the same values within the driver model's rounding (last bits of numpy's SIMD
kernels and BLAS differ between processors, and a few samples may land one float32 or 1 mA
step apart). ``--payloads OUT``
writes the payload sidecar of the run (which payload hung on the flange when, for
``identify --payloads``).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core.compensation import TorqueEstimator
from ..core.nullspace import NullSpaceProjector
from ..exceptions import InvalidValue, NullspaceCollisionError
from ..sim import (
    NominalParameters,
    Scenario,
    SimRun,
    Simulator,
    Truth,
    load_nominal,
    load_scenario,
    scenario_names,
)

__all__ = [
    'BASE_FRAME',
    'JOINT_STATES_TOPIC',
    'JOINT_STATE_FRAME',
    'TRUTH_TOPICS',
    'add_arguments',
    'command',
    'null_space_peaks',
    'plot_run',
    'simulate',
    'summarize',
    'write_bag',
    'write_payloads',
]

#: The mock's topics with its node ``mock_xarm`` in the root namespace (see
#: :mod:`nullspace_collision.nodes.mock_xarm_node`): ``joint_states`` is relative, the ground
#: truth is under the node's private namespace.
JOINT_STATES_TOPIC = '/joint_states'
TRUTH_TOPICS: dict[str, tuple[str, str]] = {
    'command': ('/mock_xarm/command_number', 'std_msgs/msg/Int32'),
    'collision': ('/mock_xarm/ground_truth/collision', 'std_msgs/msg/Bool'),
    'manipulation_wrench': ('/mock_xarm/ground_truth/manipulation_wrench',
                            'geometry_msgs/msg/WrenchStamped'),
    'collision_wrench': ('/mock_xarm/ground_truth/collision_wrench',
                         'geometry_msgs/msg/WrenchStamped'),
}
#: ``header.frame_id`` of the joint states (xarm_ros2's) and of the wrenches (the mock's).
JOINT_STATE_FRAME = 'joint-state data'
BASE_FRAME = 'link_base'
#: CDR encapsulation header, little endian (what rclpy publishes).
_CDR_LE = b'\x00\x01\x00\x00'


def null_space_peaks(run: SimRun, truth: Truth,
                     nominal: NominalParameters | None = None) -> dict[str, dict[str, float]]:
    """Return the largest ``||tau_n||`` [N·m] with nominal and with true parameters.

    ``tau_ext = K_tau i - g(q) - tau_f(dq)`` from the reported signals, projected with the
    nominal task directions (the paper's ``v = [0, 1, 0, 0, 0, 0]``); the inertial terms are
    not removed, as a detector would not.

    Args:
        run: the simulated run.
        truth: its hardware (true gravity, torque constants and friction).
        nominal: the nominal parameters (default: ``config/xarm6_nominal.yaml``).

    Returns:
        ``{'nominal': {...}, 'true': {...}}``, each with ``collision_free`` (samples without a
        collision force) and ``collision`` (0 when there is none).
    """
    nominal = load_nominal() if nominal is None else nominal
    model = nominal.model()
    estimators = {
        'nominal': nominal.estimator(model),
        'true': TorqueEstimator(truth.model, torque_constants=truth.torque_constants,
                                friction=truth.friction),
    }
    projector = NullSpaceProjector(6, model.n, nominal.directions)
    jac = model.jacobian(run.q)
    out: dict[str, dict[str, float]] = {}
    for name, estimator in estimators.items():
        tau_ext = estimator.estimate(run.q, run.dq, run.effort)
        norm = np.linalg.norm(projector.torque(jac, tau_ext), axis=-1)
        free, hit = norm[~run.collision], norm[run.collision]
        out[name] = {'collision_free': round(float(free.max(initial=0.0)), 3),
                     'collision': round(float(hit.max(initial=0.0)), 3)}
    return out


def summarize(run: SimRun, scenario: Scenario) -> dict[str, Any]:
    """Return the run's summary as plain JSON-ready values.

    Args:
        run: the simulated run.
        scenario: its scenario.

    Returns:
        ``scenario``, ``description``, ``seed``, ``rate_hz``, ``samples``, ``duration_s``,
        ``cycle_duration_s``, ``cycles``, ``commands_run`` (command changes + 1),
        ``command_numbers``, ``contact_peak_n`` (largest force per contact [N]),
        ``collision_samples``, ``manipulation_samples``, ``max_current_a`` per joint [A],
        ``null_space_torque_max_nm`` (:func:`null_space_peaks`).
    """
    changes = int(np.count_nonzero(np.diff(run.command))) + 1 if len(run) else 0
    return {
        'scenario': scenario.name,
        'description': scenario.description,
        'seed': run.seed,
        'rate_hz': run.rate_hz,
        'samples': len(run),
        'duration_s': round(run.duration, 6),
        'cycle_duration_s': round(scenario.cycle_duration, 6),
        'cycles': int(run.cycle[-1]) + 1 if len(run) else 0,
        'commands_run': changes,
        'command_numbers': sorted(int(c) for c in np.unique(run.command)),
        'contact_peak_n': {k: round(v, 3) for k, v in run.contact_peak().items()},
        'collision_samples': int(np.count_nonzero(run.collision)),
        'manipulation_samples': int(np.count_nonzero(run.manipulation)),
        'max_current_a': {name: round(float(v), 3) for name, v in
                          zip(run.joint_names, np.abs(run.effort).max(axis=0), strict=True)},
        'null_space_torque_max_nm': null_space_peaks(run, scenario.truth),
    }


def _text(summary: dict[str, Any]) -> str:
    lines = [
        f"scenario     {summary['scenario']}: {summary['description']}",
        f"duration     {summary['duration_s']:.2f} s ({summary['cycles']} cycle(s) of "
        f"{summary['cycle_duration_s']:.2f} s)",
        f"samples      {summary['samples']} at {summary['rate_hz']:g} Hz, seed "
        f"{summary['seed']}",
        f"commands     {summary['commands_run']} run, numbers "
        f"{', '.join(map(str, summary['command_numbers']))}",
    ]
    peaks = summary['contact_peak_n']
    if peaks:
        for name, peak in peaks.items():
            lines.append(f'max force    {name}: {peak:.1f} N')
    else:
        lines.append('max force    no contacts')
    lines.append(f"contact      {summary['collision_samples']} collision samples, "
                 f"{summary['manipulation_samples']} manipulation samples")
    currents = ', '.join(f'{k} {v:.2f}' for k, v in summary['max_current_a'].items())
    lines.append(f'max |i| [A]  {currents}')
    for name, peaks in summary['null_space_torque_max_nm'].items():
        lines.append(f"max ||tau_n|| {name} parameters: {peaks['collision_free']:.2f} N·m "
                     f"collision-free, {peaks['collision']:.2f} N·m in collision")
    return '\n'.join(lines)


def plot_run(run: SimRun, path: str | Path, title: str = '') -> Path:
    """Draw joint positions, motor currents, contact forces and command numbers to a PNG.

    Args:
        run: the simulated run.
        path: the image file to write (its folder is created).
        title: the figure title (default: the scenario's name).

    Returns:
        The written path.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(4, 1, figsize=(11, 9.5), sharex=True,
                             gridspec_kw={'height_ratios': [3, 3, 2.4, 1.4]})
    t = run.t - run.t[0]
    for j, name in enumerate(run.joint_names):
        style = '-' if j < 3 else '--'  # joints 4-6 dashed: they often overlap 1-3
        axes[0].plot(t, run.q[:, j], ls=style, lw=1.3, label=name)
        axes[1].plot(t, run.effort[:, j], ls=style, lw=0.7, label=name)
    axes[0].set_ylabel('joint position [rad]')
    axes[1].set_ylabel('motor current [A]')
    axes[0].legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=9, frameon=False)
    axes[1].legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=9, frameon=False)
    kinds = dict(zip(run.contact_names, run.contact_kinds, strict=True))
    if run.contact_names:
        magnitude = np.linalg.norm(run.contact_forces, axis=-1)
        for c, name in enumerate(run.contact_names):
            axes[2].plot(t, magnitude[:, c], lw=1.4, label=f'{name} ({kinds[name]})')
        axes[2].legend(loc='upper left', bbox_to_anchor=(1.005, 1.0), fontsize=9,
                       frameon=False)
    else:
        axes[2].text(0.5, 0.5, 'no contacts', ha='center', va='center',
                     transform=axes[2].transAxes, color='0.4')
    axes[2].set_ylabel('force applied [N]')
    axes[3].step(t, run.command, where='post', color='k', lw=1.2)
    axes[3].set_ylabel('command No.')
    axes[3].set_xlabel('time [s]')
    commands = np.unique(run.command)
    if commands.size <= 12:
        axes[3].set_yticks(commands)
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.margins(x=0.0)
    fig.suptitle(title or f'simulate {run.scenario} (seed {run.seed}, {run.rate_hz:g} Hz)')
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _scalar_rows(values: ArrayLike, dtype: str) -> NDArray[np.uint8]:
    """Return one std_msgs scalar message per value as rclpy serializes it (padded to 4)."""
    data = np.asarray(values).astype(dtype).reshape(-1)
    size = 4 + ((data.dtype.itemsize + 3) // 4) * 4
    rows = np.zeros((data.size, size), dtype=np.uint8)
    rows[:, :4] = np.frombuffer(_CDR_LE, dtype=np.uint8)
    rows[:, 4:4 + data.dtype.itemsize] = data.view(np.uint8).reshape(data.size, -1)
    return rows


def _wrench_rows(stamp_ns: ArrayLike, wrench: ArrayLike,
                 frame_id: str = BASE_FRAME) -> NDArray[np.uint8]:
    """Return geometry_msgs/WrenchStamped messages (CDR, little endian), one per row."""
    stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    values = np.asarray(wrench, dtype='<f8').reshape(-1, 6)
    text = frame_id.encode('utf-8') + b'\x00'
    start = 16 + len(text)  # after encapsulation, stamp (8) and the string's length (4)
    start += -(start - 4) % 8  # doubles are 8-aligned from the end of the encapsulation
    rows = np.zeros((stamps.size, start + 48), dtype=np.uint8)
    rows[:, :4] = np.frombuffer(_CDR_LE, dtype=np.uint8)
    sec, nanosec = np.divmod(stamps, 1_000_000_000)
    rows[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(-1, 4)
    rows[:, 8:12] = nanosec.astype('<u4').view(np.uint8).reshape(-1, 4)
    rows[:, 12:16] = np.frombuffer(np.array([len(text)], dtype='<u4').tobytes(), np.uint8)
    rows[:, 16:16 + len(text)] = np.frombuffer(text, dtype=np.uint8)
    rows[:, start:] = values.view(np.uint8).reshape(-1, 48)
    return rows


def write_bag(run: SimRun, path: str | Path, *, truth: Sequence[str] | None = None,
              compression: Literal['zstd', 'lz4'] | None = 'zstd',
              custom_data: dict[str, str] | None = None) -> Path:
    """Record ``run`` as the mock publishes it: a rosbag2 MCAP bag (see the module docstring).

    Args:
        run: the simulated run.
        path: the bag directory to create (must not exist, or be empty).
        truth: which ground-truth topics to record beside ``/joint_states``, as keys of
            :data:`TRUTH_TOPICS` (``command``, ``collision``, ``manipulation_wrench``,
            ``collision_wrench``); None for all of them, as ``record`` of every mock topic.
        compression: chunk compression (``'zstd'``, ``'lz4'`` or None).
        custom_data: extra ``metadata.yaml`` ``custom_data`` entries (the scenario, seed and
            rate are always written).

    Returns:
        The bag directory.

    Raises:
        InvalidValue: the path exists and is not an empty directory, or an unknown topic key.
        BagFormatError: it cannot be written.
    """
    from ..bag.cdr import encode_joint_states
    from ..bag.writer import BagWriter

    keys = list(TRUTH_TOPICS) if truth is None else list(truth)
    for key in keys:
        if key not in TRUTH_TOPICS:
            raise InvalidValue('--bag-truth', repr(key),
                               f'ground-truth topics among {", ".join(TRUTH_TOPICS)}')

    custom = {'generator': 'nullspace-collision simulate', 'scenario': run.scenario,
              'seed': str(run.seed), 'rate_hz': f'{run.rate_hz:g}'}
    custom.update(custom_data or {})
    stamps = run.stamp_ns
    encoders = {
        'command': lambda: _scalar_rows(run.command, '<i4'),
        'collision': lambda: _scalar_rows(run.collision, 'u1'),
        'manipulation_wrench': lambda: _wrench_rows(stamps, run.manipulation_wrench),
        'collision_wrench': lambda: _wrench_rows(stamps, run.collision_wrench),
    }
    rows = [(JOINT_STATES_TOPIC, encode_joint_states(stamps, run.joint_names, run.q, run.dq,
                                                     run.effort, JOINT_STATE_FRAME))]
    rows += [(TRUTH_TOPICS[key][0], encoders[key]()) for key in TRUTH_TOPICS if key in keys]
    with BagWriter(path, compression=compression, custom_data=custom) as bag:
        bag.add_topic(JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState')
        for key, (topic, msgtype) in TRUTH_TOPICS.items():
            if key in keys:
                bag.add_topic(topic, msgtype)
        blobs = [(topic, [row.tobytes() for row in data]) for topic, data in rows]
        write = bag.write
        for k, stamp in enumerate(stamps.tolist()):
            for topic, messages in blobs:
                write(topic, stamp, messages[k])
    return Path(path)


def write_payloads(run: SimRun, path: str | Path) -> Path:
    """Write the payload sidecar of ``run``: which payload hung on the flange when.

    One segment per run of samples with the same payload (mass and centre of mass), from its
    first to its last sample, times in seconds after the first sample as ``identify``
    computes them from the stamps (not rounded: a rounded end can leave out a segment's last
    sample), in the format of :func:`~nullspace_collision.payload_file.load_payloads`.

    Returns:
        The file written.
    """
    from ..payload_file import PayloadSegment, save_payloads

    t = (run.stamp_ns - run.stamp_ns[0]) * 1e-9
    key = np.column_stack([run.payload_mass, run.payload_com])
    changes = np.flatnonzero(np.any(key[1:] != key[:-1], axis=1)) + 1
    starts = np.concatenate([[0], changes])
    stops = np.concatenate([changes, [len(t)]])
    segments = [PayloadSegment(float(t[a]), float(t[b - 1]), float(key[a, 0]),
                               (float(key[a, 1]), float(key[a, 2]), float(key[a, 3])))
                for a, b in zip(starts, stops, strict=True)]
    return save_payloads(path, segments, description=f'the payloads of simulate '
                                                     f'{run.scenario} (seed {run.seed})')


def simulate(scenario: str, *, seed: int = 0, rate_hz: float | None = None,
             duration: float | None = None, plot: str | Path | None = None,
             as_json: bool = False, noise: bool = True, bag: str | Path | None = None,
             bag_truth: Sequence[str] | None = None,
             payloads: str | Path | None = None) -> int:
    """Run ``scenario``, print its summary, optionally plot it; return the exit code.

    Args:
        scenario: a shipped scenario's name or a YAML path.
        seed: the noise seed.
        rate_hz: sample rate [Hz] (default: the scenario's).
        duration: run length [s] (default: the scenario's cycles).
        plot: a PNG to draw, or None.
        as_json: print one JSON object instead of text.
        noise: False for exact, noise-free signals.
        bag: a rosbag2 bag directory to record the run into (see :func:`write_bag`), or None.
        bag_truth: the ground-truth topics to record (keys of :data:`TRUTH_TOPICS`); None
            for all.
        payloads: a payload sidecar file to write (see :func:`write_payloads`), or None.

    Raises:
        UnknownName, ConfigError, InvalidValue: a bad scenario, rate or duration.
        BagFormatError: the bag cannot be written.
    """
    loaded = load_scenario(scenario)
    sim = Simulator(loaded, seed=seed, rate_hz=rate_hz, noise=noise)
    run = sim.run(duration)
    summary = summarize(run, loaded)
    if bag is not None:
        summary['bag'] = str(write_bag(run, bag, truth=bag_truth))
    if payloads is not None:
        summary['payloads'] = str(write_payloads(run, payloads))
    if plot is not None:
        summary['plot'] = str(plot_run(run, plot))
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        print(_text(summary))
        for key in ('bag', 'payloads', 'plot'):
            if key in summary:
                print(f'{key:12s} {summary[key]}')
    return 0


def command(args: argparse.Namespace) -> int:
    """Run the ``simulate`` sub-command from parsed arguments."""
    return simulate(args.scenario, seed=args.seed, rate_hz=args.rate, duration=args.duration,
                    plot=args.plot, as_json=args.json, noise=not args.no_noise, bag=args.bag,
                    bag_truth=_truth_keys(args.bag_truth), payloads=args.payloads)


def _truth_keys(text: str | None) -> list[str] | None:
    """Return the keys of ``--bag-truth`` (comma-separated; ``all`` or None: every topic)."""
    if text is None or text.strip() == 'all':
        return None
    if text.strip() == 'none':
        return []
    return [key.strip() for key in text.split(',') if key.strip()]


#: One line for ``nullspace-collision --help``.
HELP = 'run a scenario on the simulated xArm 6'

#: The text above the options in ``nullspace-collision simulate --help``.
DESCRIPTION = """\
Run a scenario on the simulated xArm 6 and summarise it.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``simulate`` options to its parser."""
    try:
        names = ', '.join(scenario_names())
    except NullspaceCollisionError:  # no config directory: the help must still work
        names = 'see config/scenarios'
    parser.description = f'{DESCRIPTION} Scenarios: {names} (or a YAML path).'
    parser.add_argument('scenario', metavar='SCENARIO', help='scenario name or YAML file')
    parser.add_argument('--seed', type=int, default=0, help='noise seed (default 0)')
    parser.add_argument('--rate', type=float, default=None, metavar='HZ',
                        help="sample rate [Hz] (default: the scenario's, 100)")
    parser.add_argument('--duration', type=float, default=None, metavar='S',
                        help="run length [s] (default: the scenario's cycles)")
    parser.add_argument('--plot', default=None, metavar='OUT.png',
                        help='draw positions, currents, forces and commands to a PNG')
    parser.add_argument('--json', action='store_true', help='print the summary as JSON')
    parser.add_argument('--bag', default=None, metavar='OUT',
                        help='record the run as a rosbag2 MCAP bag directory with the mock\'s '
                             'topics (/joint_states, /mock_xarm/...)')
    parser.add_argument('--bag-truth', default=None, metavar='KEYS',
                        help='ground-truth topics to record with --bag, comma-separated among '
                             f'{",".join(TRUTH_TOPICS)}; all (default) or none')
    parser.add_argument('--payloads', default=None, metavar='OUT.yaml',
                        help='write the payload sidecar (for identify --payloads)')
    parser.add_argument('--no-noise', action='store_true',
                        help='report exact signals (no noise, quantisation or float32)')
