# SPDX-License-Identifier: BSD-3-Clause
"""Bad configuration: every executable refuses it with one line, and live changes are refused.

- The ``detector`` started with a bad parameter, parameters file or URDF exits non-zero with
  one line on stderr naming the parameter and the value (no traceback).
- Live changes of the running detector's parameters to bad values are refused with a reason
  naming them, and the old value stays in use.
- Every ``nullspace-collision`` command with a missing file, a bad number or an unknown name,
  ``mock_xarm`` and ``replay`` with bad arguments, and bad scenario files given to
  ``simulate`` and to ``mock_xarm``: one line on stderr, non-zero exit, no traceback.

Every case runs the executable's ``main`` in this process (output captured at the file
descriptors, so native libraries' lines count too); a representative subset also runs as real
processes, three at a time. All on a ROS domain leased for the module; DDS stays on loopback.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
import importlib
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from repo_files import BAGS, REPO
from ros_helpers import (
    ARM,
    MOCK_MODULE,
    Q0,
    DetectorSession,
    arm_message,
    detector_command,
    leased_domain,
    module_command,
    ros_env,
)

from nullspace_collision.config import DetectorConfig, build_pipeline

BIN = Path(sys.executable).parent
CLI = str(BIN / 'nullspace-collision')
PLANAR = REPO / 'test' / 'data' / 'planar_2link.urdf'
K_TAU = '[10.0,10.0,6.4,6.4,6.4,4.0]'
RUN_TIMEOUT = 120.0


@dataclass(frozen=True)
class Case:
    """One bad invocation: the command, and words its one error line must contain."""

    cmd: tuple[str, ...]
    words: tuple[str, ...]
    prefix: str
    code: int | None = 2


def _files(root: Path) -> dict[str, Path]:
    """Write the bad (and a few good) input files the cases use; return them by name."""
    files = {
        'not yaml': 'a: [1\n',
        'plain mapping': 'threshold: 3.0\n',
        'negative threshold': '/**:\n  ros__parameters:\n    threshold: -3.0\n',
        'mixed list': '/**:\n  ros__parameters:\n    tcp_offset: [0.0, "a", 0.0]\n',
        'not urdf': '<robot name="x"><link name=\n',
        'scenario list': '- a\n- b\n',
        'scenario key': 'base: free_motion\nfoo: 1\n',
        'scenario cycles': 'base: free_motion\ncycles: -1\n',
        'scenario base': 'base: nowhere\n',
        'scenario link': ('base: free_motion\ncontacts:\n  - name: x\n    kind: collision\n'
                          '    link: link99\n    point: [0, 0, 0]\n    force: [1, 0, 0]\n'
                          '    start: 1.0\n    duration: 1.0\n'),
        'scenario force': ('base: free_motion\ncontacts:\n  - name: x\n    kind: collision\n'
                           '    link: link3\n    point: [0, 0, 0]\n    force: [1, 0]\n'
                           '    start: 1.0\n    duration: 1.0\n'),
        'mcap junk': 'this is not an MCAP file\n',
    }
    out = {}
    for name, text in files.items():
        path = root / (name.replace(' ', '_') + ('.mcap' if 'mcap' in name else '.yaml'))
        path.write_text(text, encoding='utf-8')
        out[name] = path
    out['not urdf'] = out['not urdf'].rename(root / 'not_urdf.urdf')
    (root / 'folder').mkdir()
    out['folder'] = root / 'folder'
    bad_urdf = root / 'detector_bad_urdf.yaml'
    bad_urdf.write_text(f'/**:\n  ros__parameters:\n    robot_description_file: '
                        f'{out["not urdf"]}\n', encoding='utf-8')
    out['config with bad urdf'] = bad_urdf
    return out


def detector_cases(f: dict[str, Path]) -> dict[str, Case]:
    """Return the detector start-up cases (parameters, files, URDF) by name."""
    def node(*params: str, words: tuple[str, ...], file: Path | None = None) -> Case:
        return Case(tuple(detector_command(*params, params_file=file)), words,
                    'detector: error: ')

    return {
        'negative threshold': node('threshold:=-1.0', words=('threshold', '-1.0')),
        'zero threshold': node('threshold:=0.0', words=('threshold', '0.0', '> 0')),
        'NaN threshold': node('threshold:=.nan', words=('threshold', 'nan', 'finite')),
        'threshold not a number': node('threshold:=abc', words=('threshold', "'abc'")),
        'tcp_offset of two': node('tcp_offset:=[0.0,0.1]', words=('tcp_offset', 'three')),
        'joint_names too few': node('joint_names:=[joint1,joint2]',
                                    words=('joint_names', 'missing')),
        'joint_names unknown': node('joint_names:=[a,b,c,d,e,f]', words=('joint_names', "'a'")),
        'joint_names repeated': node(
            'joint_names:=[joint1,joint1,joint3,joint4,joint5,joint6]',
            words=('joint_names', "'joint1' repeats")),
        'zero direction': node('task_directions:=[0.0,0.0,0.0,0.0,0.0,0.0]',
                               words=('task_directions', 'all zeros')),
        'dependent directions': node(
            'task_directions:=[0.0,1.0,0.0,0.0,0.0,0.0,0.0,2.0,0.0,0.0,0.0,0.0]',
            words=('task_directions', 'linearly independent')),
        'directions not of six': node('task_directions:=[0.0,1.0,0.0]',
                                      words=('task_directions', 'multiple of 6')),
        'six directions': node(
            'task_directions:=' + str(np.eye(6).ravel().tolist()).replace(' ', ''),
            words=('task_directions', 'fewer than 6 directions')),
        'unknown task_frame': node('task_frame:=world', words=('task_frame', "'world'")),
        'unknown tip_frame': node('tip_frame:=nowhere', words=('tip_frame', "'nowhere'")),
        'unknown effort_unit': node('effort_unit:=volts', words=('effort_unit', "'volts'")),
        'current without constants': node('effort_unit:=current',
                                          words=('torque_constants', "'current'")),
        'constants of two': node('effort_unit:=current', 'torque_constants:=[1.0,2.0]',
                                 words=('torque_constants', '6 numbers')),
        'zero constant': node('effort_unit:=current',
                              'torque_constants:=[10.0,10.0,6.4,6.4,6.4,0.0]',
                              words=('torque_constants', 'non-zero')),
        'identified without file': node('gravity_compensation:=identified',
                                        words=('gravity_parameters', 'identified')),
        'identified file missing': node('gravity_compensation:=identified',
                                        'gravity_parameters:=no_such_file.yaml',
                                        words=('gravity_parameters', 'does not exist')),
        'identified file malformed': node('gravity_compensation:=identified',
                                          f'gravity_parameters:={f["not yaml"]}',
                                          words=('gravity_parameters', 'YAML')),
        'friction without lists': node('friction_compensation:=true',
                                       f'torque_constants:={K_TAU}',
                                       words=('friction_s', 'friction_compensation')),
        'debounce zero': node('debounce_samples:=0', words=('debounce_samples', '0')),
        'debounce fraction': node('debounce_samples:=2.5', words=('debounce_samples', '2.5')),
        'latch not a bool': node('latch:=maybe', words=('latch', "'maybe'")),
        'stale_timeout zero': node('stale_timeout:=0.0', words=('stale_timeout', '0.0')),
        'stale_timeout negative': node('stale_timeout:=-1.0', words=('stale_timeout', '-1.0')),
        'fail_safe not a bool': node('fail_safe:=3', words=('fail_safe', '3')),
        'gain_limit below one': node('gain_limit:=0.5', words=('gain_limit', '0.5')),
        'min_rate negative': node('min_rate:=-1.0', words=('min_rate', '-1.0')),
        'URDF missing': node('robot_description_file:=no_such.urdf',
                             words=('robot_description_file', "'no_such.urdf'",
                                    'does not exist')),
        'URDF malformed': node(f'robot_description_file:={f["not urdf"]}',
                               words=('robot_description_file', 'not a valid URDF')),
        'URDF a folder': node(f'robot_description_file:={f["folder"]}',
                              words=('robot_description_file', 'is not a file')),
        'URDF of other joints': node(f'robot_description_file:={PLANAR}', 'tip_frame:=tcp',
                                     words=('joint_names', "'joint3'", 'joints: joint1, '
                                            'joint2')),
        'params file missing': node(file=f['folder'] / 'none.yaml',
                                    words=('--params-file', 'none.yaml', 'cannot be read')),
        'params file not YAML': node(file=f['not yaml'],
                                     words=('--params-file', 'not valid YAML', 'line 2')),
        'params file plain': node(file=f['plain mapping'],
                                  words=('--params-file', 'ros__parameters')),
        'params file bad value': node(file=f['negative threshold'],
                                      words=('threshold', '-3.0')),
        'params file mixed list': node(file=f['mixed list'],
                                       words=('params file', 'same type')),
        'params file with bad URDF': node(file=f['config with bad urdf'],
                                          words=('robot_description_file', 'not a valid URDF')),
        'override without value': node('threshold', words=('parameter override rule',
                                                           'threshold')),
        'unknown ROS argument': Case(tuple(detector_command()) + ('--bogus',),
                                     ('unknown ROS arguments', '--bogus'), 'detector: error: '),
    }


def cli_cases(f: dict[str, Path]) -> dict[str, Case]:
    """Return the CLI, mock_xarm and replay cases by name."""
    def cli(command: str, *args: str, words: tuple[str, ...]) -> Case:
        prefix = f'nullspace-collision {command}: error: ' if command else \
            'nullspace-collision: error: '
        return Case((CLI, *((command,) if command else ()), *args), words, prefix)

    def mock(*params: str, words: tuple[str, ...], file: Path | None = None) -> Case:
        return Case(tuple(module_command(MOCK_MODULE, *params, params_file=file)), words,
                    'mock_xarm: error: ')

    def replay(*args: str, words: tuple[str, ...], code: int | None = None) -> Case:
        return Case((str(BIN / 'replay'), *args), words, 'replay: error: ', code)

    bag = str(BAGS / 'free_motion')
    cases = {
        'unknown command': cli('', 'bogus', words=('invalid choice', "'bogus'")),
        'unknown option': cli('', 'paper-table', '--bogus', words=('--bogus',)),
        'simulate unknown scenario': cli('simulate', 'nowhere', words=("'nowhere'",
                                                                      'paper_u_cycle')),
        'simulate bad rate': cli('simulate', 'free_motion', '--rate', '-5',
                                 words=('rate_hz', '-5.0')),
        'simulate duration not a number': cli('simulate', 'free_motion', '--duration', 'abc',
                                              words=('--duration', "'abc'")),
        'simulate negative duration': cli('simulate', 'free_motion', '--duration', '-1',
                                          words=('duration', '-1.0')),
        'simulate negative seed': cli('simulate', 'free_motion', '--seed', '-3',
                                      words=('seed', '-3')),
        'identify nothing': cli('identify', words=('nothing to do',)),
        'identify missing bag': cli('identify', '--friction', str(f['folder'] / 'none'),
                                    words=('none', 'no such bag')),
        'identify junk bag': cli('identify', '--gravity', str(f['mcap junk']),
                                 words=('not an MCAP file',)),
        'calibrate missing bag': cli('calibrate', str(f['folder'] / 'none'),
                                     words=('no such bag',)),
        'calibrate empty folder': cli('calibrate', str(f['folder']), words=('not a bag',)),
        'calibrate bad factor': cli('calibrate', bag, '--factor', '-1',
                                    words=('--factor', '-1.0')),
        'calibrate bad quantile': cli('calibrate', bag, '--quantile', '2',
                                      words=('--quantile', '2.0')),
        'calibrate config with bad URDF': cli('calibrate', bag, '--config',
                                              str(f['config with bad urdf']),
                                              words=('robot_description_file',
                                                     'not a valid URDF')),
        'analyze missing bag': cli('analyze', str(f['folder'] / 'none'),
                                   words=('no such bag',)),
        'analyze bad threshold': cli('analyze', bag, '--threshold', '-1',
                                     words=('threshold', '-1.0')),
        'analyze config not YAML': cli('analyze', bag, '--config', str(f['not yaml']),
                                       words=('not valid YAML',)),
        'analyze config with bad URDF': cli('analyze', bag, '--config',
                                            str(f['config with bad urdf']),
                                            words=('robot_description_file',
                                                   'not a valid URDF')),
        'analyze missing params': cli('analyze', bag, '--params', str(f['folder'] / 'n.yaml'),
                                      words=('n.yaml', 'does not exist')),
        'analyze unknown topic': cli('analyze', bag, '--topic', '/nowhere',
                                     words=("'/nowhere'", '/joint_states')),
        'demo unknown scenario': cli('demo', '--scenario', 'nowhere', words=("'nowhere'",)),
        'demo negative duration': cli('demo', '--duration', '-1', words=('--duration',
                                                                          '-1.0')),
        'demo missing params': cli('demo', '--params', str(f['folder'] / 'n.yaml'),
                                   words=('n.yaml', 'cannot read')),
        'demo bad threshold': cli('demo', '--threshold', 'abc', words=('--threshold',
                                                                        "'abc'")),
        'demo zero rate': cli('demo', '--rate', '0', words=('rate_hz', '0.0')),
        'mock unknown scenario': mock('scenario:=nowhere', words=("'nowhere'",)),
        'mock negative rate': mock('rate_hz:=-5.0', words=('rate_hz', '-5.0')),
        'mock rate not a number': mock('rate_hz:=abc', words=('rate_hz', "'abc'")),
        'mock negative seed': mock('seed:=-1', words=('seed', '-1')),
        'replay missing bag': replay(str(f['folder'] / 'none'), words=('no such bag',)),
        'replay junk bag': replay(str(f['mcap junk']), words=('not an MCAP file',)),
        'replay bad rate': replay(bag, '--rate', '-1', words=('--rate', '-1.0')),
        'identify malformed URDF': cli('identify', '--gravity',
                                       str(BAGS / 'ident_gravity'), '--urdf',
                                       str(f['not urdf']), words=('not a valid URDF',)),
        'mock params file missing': mock(file=f['folder'] / 'none.yaml', words=('none.yaml',)),
    }
    for name in ('list', 'key', 'cycles', 'base', 'link', 'force'):
        path = str(f[f'scenario {name}'])
        cases[f'simulate scenario {name}'] = cli('simulate', path, words=(path,))
        cases[f'mock scenario {name}'] = mock(f'scenario:={path}', words=(path,))
    cases['simulate scenario not YAML'] = cli('simulate', str(f['not yaml']),
                                              words=('not valid YAML',))
    cases['mock scenario not YAML'] = mock(f'scenario:={f["not yaml"]}',
                                           words=('not valid YAML',))
    return cases


#: Cases also run as real processes (the others run the same ``main`` in this process).
PROCESS_CASES = (
    'detector negative threshold', 'detector params file not YAML',
    'detector override without value', 'detector URDF malformed',
    'detector unknown ROS argument', 'detector URDF of other joints',
    'unknown command', 'simulate unknown scenario', 'simulate scenario key',
    'simulate duration not a number', 'identify junk bag', 'calibrate bad factor',
    'analyze config with bad URDF', 'demo bad threshold', 'mock scenario link',
    'mock negative rate', 'replay missing bag', 'identify malformed URDF',
    'mock params file missing',
)


@dataclass(frozen=True)
class Outcome:
    """What a bad invocation did."""

    code: int | None
    stdout: str
    stderr: str


def _run(case: Case, env: dict[str, str], cwd: Path) -> Outcome:
    try:
        done = subprocess.run(list(case.cmd), capture_output=True, text=True, env=env,
                              timeout=RUN_TIMEOUT, cwd=cwd, check=False)
    except subprocess.TimeoutExpired as err:
        return Outcome(None, str(err.stdout or ''), f'timed out: {err}')
    return Outcome(done.returncode, done.stdout, done.stderr)


def _run_here(case: Case, capfd: pytest.CaptureFixture[str]) -> Outcome:
    """Run the case's ``main`` in this process; return its exit code and output."""
    cmd = list(case.cmd)
    if cmd[0] == CLI:
        from nullspace_collision import cli

        def call() -> int:
            return cli.main(cmd[1:])
    elif cmd[0] == sys.executable:
        module = importlib.import_module(cmd[2])

        def call() -> int:
            return int(module.main([cmd[2].rsplit('.', 1)[-1], *cmd[3:]]))
    else:
        from nullspace_collision.nodes import replay_node

        def call() -> int:
            return replay_node.main(['replay', *cmd[1:]])
    capfd.readouterr()
    try:
        code: int | None = call()
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    out, err = capfd.readouterr()
    return Outcome(code, out, err)


def _unwrap(case: object) -> Case:
    return case.values[0] if hasattr(case, 'values') else case  # type: ignore[attr-defined]


@pytest.fixture(scope='module')
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Return the bad input files of the module."""
    return _files(tmp_path_factory.mktemp('bad_config'))


@pytest.fixture(scope='module')
def domain() -> Iterator[int]:
    """Return a ROS domain leased for the module."""
    yield from leased_domain()


def all_cases(files: dict[str, Path]) -> dict[str, object]:
    """Return every case by name (detector cases prefixed ``detector``)."""
    return {**{f'detector {k}': v for k, v in detector_cases(files).items()},
            **cli_cases(files)}


@pytest.fixture(scope='module')
def outcomes(files: dict[str, Path], domain: int) -> dict[str, Outcome]:
    """Run the :data:`PROCESS_CASES` as processes, three at a time; return what each did."""
    cases = all_cases(files)
    env = ros_env(domain)
    with ThreadPoolExecutor(max_workers=3) as pool:
        futures = {name: pool.submit(_run, _unwrap(cases[name]), env, files['folder'])
                   for name in PROCESS_CASES}
        return {name: future.result() for name, future in futures.items()}


def _names(cases: dict[str, object], only: tuple[str, ...] | None = None) -> list[object]:
    return [pytest.param(k, marks=v.marks, id=k) if hasattr(v, 'marks') else
            pytest.param(k, id=k) for k, v in cases.items() if only is None or k in only]


_PLACEHOLDER = {name: Path('x') for name in (
    'not yaml', 'plain mapping', 'negative threshold', 'mixed list', 'not urdf', 'folder',
    'mcap junk', 'config with bad urdf', *(f'scenario {n}' for n in (
        'list', 'key', 'cycles', 'base', 'link', 'force')))}
ALL_CASES = _names(all_cases(_PLACEHOLDER))
PROCESSES = _names(all_cases(_PLACEHOLDER), PROCESS_CASES)


def check_one_line(case: Case, outcome: Outcome) -> None:
    """Exit non-zero, one line on stderr with the prefix and the words, no traceback."""
    lines = [line for line in outcome.stderr.splitlines() if line.strip()]
    assert outcome.code is not None and outcome.code != 0, outcome
    if case.code is not None:
        assert outcome.code == case.code, outcome
    assert 'Traceback' not in outcome.stderr + outcome.stdout, outcome.stderr
    assert len(lines) == 1, outcome.stderr
    assert lines[0].startswith(case.prefix), lines[0]
    for word in case.words:
        assert word in lines[0], (word, lines[0])


@pytest.mark.parametrize('name', ALL_CASES)
def test_refuses_bad_input(name: str, files: dict[str, Path], domain: int,
                           monkeypatch: pytest.MonkeyPatch,
                           capfd: pytest.CaptureFixture[str]) -> None:
    """Bad parameters, files or arguments: non-zero exit, one line naming them, no traceback."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.chdir(files['folder'])
    case = _unwrap(all_cases(files)[name])
    check_one_line(case, _run_here(case, capfd))


@pytest.mark.parametrize('name', PROCESSES)
def test_process_refuses_bad_input(name: str, files: dict[str, Path],
                                   outcomes: dict[str, Outcome]) -> None:
    """The same as real processes: the exit code and the one line on stderr."""
    check_one_line(_unwrap(all_cases(files)[name]), outcomes[name])


# -- live changes ----------------------------------------------------------------------------
SETTINGS = {'threshold': 3.0, 'stale_timeout': 60.0, 'min_rate': 0.0}
LIVE_START = ('threshold:=3.0', 'stale_timeout:=60.0', 'min_rate:=0.0')


@pytest.fixture(scope='module')
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DetectorSession]:
    """Return a running detector and its probe."""
    s = DetectorSession(LIVE_START, tmp_path_factory.mktemp('live'))
    try:
        yield s
    finally:
        s.close()


LIVE_BAD = [
    ('threshold', -1.0, ('threshold', '-1.0')),
    ('threshold', 0.0, ('threshold', '0.0')),
    ('threshold', 'high', ('threshold', "'high'")),
    ('threshold', [1.0, 2.0], ('threshold',)),
    ('task_directions', [0.0] * 6, ('task_directions', 'all zeros')),
    ('task_directions', [0.0, 1.0, 0.0], ('task_directions', 'multiple of 6')),
    ('task_directions', [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0],
     ('task_directions', 'linearly independent')),
    ('task_directions', np.eye(6).ravel().tolist(), ('task_directions', 'fewer than 6')),
    ('debounce_samples', 0, ('debounce_samples', '0')),
    ('debounce_samples', 20_000, ('debounce_samples', '20000')),
    ('debounce_samples', 'three', ('debounce_samples', "'three'")),
    ('latch', 'yes', ('latch', "'yes'")),
    ('latch', 1, ('latch', '1')),
    ('stale_timeout', 0.0, ('stale_timeout', '0.0')),
    ('stale_timeout', -2.0, ('stale_timeout', '-2.0')),
    ('fail_safe', 'off', ('fail_safe', "'off'")),
    ('gain_limit', 0.5, ('gain_limit', '0.5')),
    ('min_rate', -1.0, ('min_rate', '-1.0')),
    ('robot_description_file', 'other.urdf', ('robot_description_file', 'read-only')),
    ('joint_names', ['a'] * 6, ('joint_names', 'read-only')),
    ('effort_unit', 'current', ('effort_unit', 'read-only')),
    ('task_frame', 'tool', ('task_frame', 'read-only')),
]


@pytest.mark.parametrize(('name', 'value', 'words'), LIVE_BAD,
                         ids=[f'{n}={v!r}'[:40] for n, v, _ in LIVE_BAD])
def test_live_change_refused(session: DetectorSession, name: str, value: object,
                             words: tuple[str, ...]) -> None:
    """A bad live change is refused with a reason naming it; the old value stays in use."""
    probe = session.probe
    old = probe.get_parameter(name)
    [result] = probe.set_parameters(**{name: value})
    assert not result.successful
    for word in words:
        assert word in result.reason, result.reason
    assert probe.get_parameter(name) == old
    assert session.process.alive


def test_unset_parameter_refused(session: DetectorSession) -> None:
    """Undeclaring (NOT_SET) a live parameter is refused; the old value stays."""
    probe = session.probe
    unset = ParameterValue(type=ParameterType.PARAMETER_NOT_SET)
    msg = ParameterMsg(name='threshold', value=unset)
    result = probe.set_parameter_msg(msg)
    assert not result.successful and 'threshold' in result.reason
    assert probe.get_parameter('threshold') == 3.0


def test_refused_change_keeps_the_old_behaviour(session: DetectorSession) -> None:
    """After refused changes the detector decides with the old threshold, then a good change."""
    probe = session.probe
    config = DetectorConfig.from_mapping(SETTINGS)
    core = build_pipeline(config)
    effort = core.model.gravity(Q0) + np.array([0.0, 2.0, -1.5, 0.0, 0.8, 0.0])
    norm = float(core.torques(Q0, np.zeros(6), effort).norm)
    assert 1.0 < norm < 3.0  # below the threshold in use, above the new one
    for bad in (-1.0, 0.0, 'x'):
        [result] = probe.set_parameters(threshold=bad)
        assert not result.successful
    stamps = session.stamps.take(2)
    [out] = probe.send([arm_message(ARM, Q0, np.zeros(6), effort, stamps[0])])
    assert np.linalg.norm(out.effort) == pytest.approx(norm, abs=1e-9)
    probe.wait_until(lambda: probe.collision[-1] is False, 'no collision at 3 N·m')
    [result] = probe.set_parameters(threshold=1.0)
    assert result.successful, result.reason
    try:
        probe.send([arm_message(ARM, Q0, np.zeros(6), effort, stamps[1])])
        probe.wait_until(lambda: probe.collision[-1] is True, 'a collision at 1 N·m')
    finally:
        [result] = probe.set_parameters(threshold=3.0)
        assert result.successful
