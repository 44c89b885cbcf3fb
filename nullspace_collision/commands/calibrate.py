# SPDX-License-Identifier: BSD-3-Clause
"""``nullspace-collision calibrate``: the collision threshold from a collision-free bag.

::

    nullspace-collision calibrate FREE_BAG... --params config/identified/my_arm.yaml
        --write config/xarm6_detector.yaml [--jobs N | --scheduler ADDRESS] [--table OUT]

Runs the detector's own batch pipeline
(:class:`~nullspace_collision.core.detector.DetectionPipeline`, built from the detector
configuration exactly as the node builds it) over the bag and prints two thresholds side by
side:

- the paper's rule, ``factor x max ||tau_n||`` (Okabe and Honda 2026, §4: 1.2 x 6 N·m);
- a quantile rule, ``factor x q-quantile of ||tau_n||`` (99.9th percentile by default);
- with ``--statistic whitened``, the chi-square rule on the whitened statistic.

Both are computed on the statistic as the detector's threshold sees it: divided by the
conditioning guard's ``max(1, gain / gain_limit)`` (:mod:`nullspace_collision.calibration`),
so a threshold calibrated here never flags a calibration sample, near a singularity or not.
``--statistic whitened`` first estimates the noise covariance of ``tau_ext`` on the bag
(:func:`~nullspace_collision.calibration.noise_covariance`) and calibrates the whitened
statistic of the generalised least-squares residual with it; ``--write`` then also writes
``statistic``, ``projection`` and ``noise_covariance``.

Why a quantile beside the maximum: the maximum of a finite recording is one sample; it grows
with the recording's length and is set by its single worst moment (one velocity reversal at an
awkward posture), so two recordings of the same work give different thresholds. A high
quantile is a stable statistic of the same distribution, and what it gives up (the top 0.1 %
of samples) is measured on the bag and printed: the samples above it and the longest run
above it, to compare with ``debounce_samples``. A mean + k sigma rule is not offered:
``||tau_n||`` is the norm of mostly systematic, posture-dependent model error, not Gaussian
noise, and its right tail is much heavier than k sigma assumes.

With ``--write`` the chosen one (``--rule``) is written as ``threshold`` into a detector
parameters file (ROS ``ros__parameters`` YAML), keeping the rest of the file as it is; with
``--params`` too, the file is also switched to that compensation (``gravity_compensation:
identified``, ``gravity_parameters``), since the threshold holds only with it.

Over several bags (paths, directories of bags, globs) the rules apply to every bag's
collision-free samples together: one threshold, the number that calibrating on the bags'
concatenation gives (:func:`~nullspace_collision.bag_calibration.calibrate_many`), printed
after a table of each bag's own figures (``--table`` writes it, ``--plot`` draws it); with
``--statistic whitened`` one noise covariance is estimated from all the bags. ``--write``
writes that threshold, and nothing when a bag failed (exit code 1).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import re
import sys
from typing import Any, TextIO

from ..bag_calibration import calibrate, calibrate_many
from ..calibration import CHI2_LEVEL, DEFAULT_QUANTILE, Calibration
from ..compensation_file import identified_overrides
from ..config import DetectorConfig, load_detector_config
from ..core.detector import PAPER_SAFETY_FACTOR
from ..exceptions import ConfigError, InvalidValue
from ..fleet import Outcome, check_jobs, expand_bags, names_one_bag
from ..fleet_table import CALIBRATE_COLUMNS, check_table, format_table, table_rows, write_outputs
from ..progress import Progress
from ..values import is_number
from . import options

__all__ = [
    'add_arguments',
    'calibrate',
    'command',
    'format_calibration',
    'run',
    'run_many',
    'write_parameters',
    'write_threshold',
]


def format_calibration(cal: Calibration, cfg: DetectorConfig, bag: str, rule: str,
                       debounce: int, where: str | None = None) -> str:
    """Return the human-readable comparison of both rules (``where``: of the max, if not t)."""
    gravity: str = cfg.gravity_compensation
    if gravity == 'identified':
        gravity += f' ({Path(cfg.gravity_parameters).name})'
    unit = '' if cfg.statistic == 'whitened' else ' N·m'
    name = 'whitened statistic' if cfg.statistic == 'whitened' else '||tau_n||'
    lines = [
        f'calibrate {Path(bag).name}: {cal.samples} collision-free samples over '
        f'{cal.duration:.1f} s' + (f' ({cal.excluded} ground-truth collision samples left out)'
                                  if cal.excluded else ''),
        f'  compensation: gravity {gravity}, effort {cfg.effort_unit}, dynamics '
        f'{cfg.dynamics}; task directions '
        f'{list(cfg.task_directions) or "full task space"} ({cfg.task_frame} frame)',
        f'  {name} (over the conditioning guard): mean {cal.mean_norm:.3f}{unit}, '
        f'{cal.quantile * 100:g}th percentile {cal.quantile_norm:.3f}{unit}, max '
        f'{cal.max_norm:.3f}{unit} {where or f"at t = {cal.max_time:.2f} s"}; largest '
        f'projector gain '
        f'{cal.max_gain:.2f}',
        f'  paper rule     {cal.factor:g} x max          = {cal.paper_threshold:.3f}{unit} '
        f'({cal.above_paper} samples above on this bag)',
        f'  quantile rule  {cal.factor:g} x q{cal.quantile * 100:g}        = '
        f'{cal.quantile_threshold:.3f}{unit} ({cal.above_quantile} samples above, longest run '
        f'{cal.longest_run_quantile}; debounce_samples is {debounce})',
    ]
    if cal.chi2_threshold is not None:
        lines.append(f'  chi2 rule      alpha {cal.chi2_level:g}       = '
                     f'{cal.chi2_threshold:.3f} ({cal.above_chi2} samples above on this bag)')
    lines.append(f'  chosen ({rule}): {cal.threshold(rule):.3f}{unit}')
    return '\n'.join(lines)


def _line(key: str) -> re.Pattern[str]:
    return re.compile(rf'^(?P<key>[ \t]*{re.escape(key)}[ \t]*:[ \t]*)(?P<value>[^#\n]*?)'
                      r'(?P<rest>[ \t]*(#.*)?)$', re.MULTILINE)


def _rounded_up(value: float) -> float:
    """Return ``value`` rounded up to 4 significant digits (never below the computed one)."""
    if value <= 0.0:
        return value
    scale = 10.0 ** (math.floor(math.log10(value)) - 3)
    return math.ceil(value / scale - 1e-9) * scale


def _scalar(value: Any) -> str:
    if isinstance(value, str):
        return json.dumps(value)  # a double-quoted YAML scalar
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_scalar(v) for v in value) + ']'  # a YAML flow sequence
    return f'{float(value):.9g}'


def write_parameters(path: str | Path, values: dict[str, Any]) -> None:
    """Set detector parameters in a parameters file, keeping everything else as it is.

    An existing ``key:`` line is edited in place (its comment kept); a missing key is added
    under the file's ``ros__parameters:`` (or at the end of a plain mapping); a missing file
    is created with a ``detector: ros__parameters:`` section. The file is loaded afterwards
    to check it; if that fails it is restored.

    Args:
        path: the parameters file.
        values: parameter name to value (str, bool or number).

    Raises:
        ConfigError: a key appears on several lines, or the result does not load or reads back
            differently (another section overrides it).
    """
    file = Path(path)
    original = file.read_text(encoding='utf-8') if file.exists() else None
    if original is None:
        text = ('# Detector parameters (nullspace_collision), written by '
                '`nullspace-collision calibrate`.\ndetector:\n  ros__parameters:\n')
    else:
        text = original
    for key, value in values.items():
        matches = list(_line(key).finditer(text))
        if len(matches) > 1:
            raise ConfigError(f'{file}: {len(matches)} {key} lines, expected at most one to '
                              f'replace')
        if matches:
            m = matches[0]
            text = text[:m.start('value')] + _scalar(value) + text[m.end('value'):]
            continue
        section = re.search(r'^([ \t]*)ros__parameters[ \t]*:[ \t]*(#.*)?\n', text,
                            re.MULTILINE)
        if section is not None:
            after = text[section.end():]
            indent_match = re.match(r'([ \t]+)\S', after)
            indent = indent_match.group(1) if indent_match else section.group(1) + '  '
            text = text[:section.end()] + f'{indent}{key}: {_scalar(value)}\n' + after
        else:
            sep = '' if text.endswith('\n') or not text else '\n'
            text = text + f'{sep}{key}: {_scalar(value)}\n'
    file.write_text(text, encoding='utf-8')

    def restore() -> None:
        if original is None:
            file.unlink()
        else:
            file.write_text(original, encoding='utf-8')

    try:
        check = load_detector_config(file).to_parameters()
    except (ConfigError, InvalidValue) as err:
        restore()
        raise ConfigError(f'{file}: writing {", ".join(values)} broke the file ({err}); left '
                          f'as it was') from err
    for key, value in values.items():
        got = check.get(key)
        if isinstance(value, (list, tuple)):
            same = isinstance(got, (list, tuple)) and len(got) == len(value) and all(
                math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-300)
                for a, b in zip(got, value, strict=True))
        elif is_number(value):
            same = is_number(got) and math.isclose(got, value, rel_tol=1e-5)
        else:
            same = key == 'gravity_parameters' or got == value
        if not same:
            restore()
            raise ConfigError(f'{file}: the written {key} {value!r} reads back as {got!r}; '
                              f'another section overrides it')


def write_threshold(path: str | Path, value: float) -> float:
    """Write ``threshold: value`` into a detector parameters file (see :func:`write_parameters`).

    Args:
        path: the parameters file.
        value: the threshold [N·m] (rounded up to 4 significant digits).

    Returns:
        The value written.

    Raises:
        ConfigError: several ``threshold:`` lines, or the result does not load.
    """
    number = _rounded_up(float(value))
    write_parameters(path, {'threshold': number})
    return number


def _write(write: str, chosen: float, cfg: DetectorConfig, *, params: str | None,
           statistic: str | None, dynamics: dict[str, Any] | None) -> tuple[float, dict[str, Any]]:
    """Write ``chosen`` (rounded up) and what it holds with into ``write``; return both."""
    written = _rounded_up(chosen)
    values: dict[str, Any] = {'threshold': written}
    also: dict[str, Any] = {}
    if params is not None:
        # The threshold only holds with the compensation it was calibrated with.
        also = identified_overrides(params, relative_to=Path(write).resolve().parent)
    also.update(dynamics or {})  # ... with the dynamics it was calibrated with
    if statistic is not None:  # ... and with the statistic and covariance it was for
        also.update({'statistic': cfg.statistic, 'projection': cfg.projection})
        if cfg.noise_covariance:  # (ROS parameter files cannot hold an empty list)
            also['noise_covariance'] = list(cfg.noise_covariance)
    values.update(also)
    write_parameters(write, values)
    return written, also


def _wrote(written: float, also: dict[str, Any], cfg: DetectorConfig, write: str) -> str:
    """Return the line that says what was written where."""
    extra = ''.join(f', {k} {v}' for k, v in also.items() if k != 'noise_covariance')
    if also.get('noise_covariance'):
        extra += ', noise_covariance (the estimate above)'
    unit = '' if cfg.statistic == 'whitened' else ' N·m'
    return f'wrote threshold {written:g}{unit}{extra} to {write}\n'


def _source(config: str | None, write: str | None) -> str | None:
    """Return the parameters file to start from: ``--config``, else an existing ``--write``."""
    return config or (write if write is not None and Path(write).is_file() else None)


def run(*, bag: str, factor: float, quantile: float, params: str | None, config: str | None,
        write: str | None, rule: str, topic: str | None, use_ground_truth: bool,
        as_json: bool, out: TextIO | None = None, statistic: str | None = None,
        chi2_level: float = CHI2_LEVEL, dynamics: dict[str, Any] | None = None) -> int:
    """Calibrate, print the rules and write the chosen one on request; return 0."""
    stream = sys.stdout if out is None else out
    cal, cfg = calibrate(bag, factor=factor, quantile=quantile, params=params,
                         config=_source(config, write), topic=topic,
                         use_ground_truth=use_ground_truth, statistic=statistic,
                         chi2_level=chi2_level, dynamics=dynamics)
    chosen = cal.threshold(rule)
    written = None
    also: dict[str, Any] = {}
    if write is not None:
        written, also = _write(write, chosen, cfg, params=params, statistic=statistic,
                               dynamics=dynamics)
    if as_json:
        data: dict[str, Any] = {k: getattr(cal, k) for k in cal.__dataclass_fields__}
        data.update({'bag': Path(bag).name, 'rule': rule, 'threshold': chosen,
                     'written': written, 'file': write})
        stream.write(json.dumps(data, indent=2) + '\n')
    else:
        stream.write(format_calibration(cal, cfg, bag, rule, cfg.debounce_samples) + '\n')
        if written is not None:
            stream.write(_wrote(written, also, cfg, write or ''))
    return 0


def _where(outcomes: list[Outcome]) -> str:
    """Return where the largest collision-free value of the bags is (bag and time in it)."""
    parts = [o for o in outcomes if o.ok]
    top = max(parts, key=lambda o: o.value.calibration.max_norm)
    return f'in {top.bag} at t = {top.value.calibration.max_time:.2f} s'


def run_many(bags: list[str], *, factor: float, quantile: float, params: str | None,
             config: str | None, write: str | None, rule: str, topic: str | None,
             use_ground_truth: bool, as_json: bool, out: TextIO | None = None,
             statistic: str | None = None, chi2_level: float = CHI2_LEVEL,
             dynamics: dict[str, Any] | None = None, jobs: int | None = None,
             scheduler: str | None = None, table: str | None = None, plot: str | None = None,
             progress: bool | None = None) -> int:
    """Calibrate over all ``bags`` together, print the table and the rules; write on request.

    The arguments are those of :func:`run`, and ``jobs``, ``scheduler``, ``table``, ``plot``
    and ``progress`` as ``analyze`` takes them. Nothing is written when a bag failed.

    Returns:
        1 if a bag failed, else 0.
    """
    stream = sys.stdout if out is None else out
    check_jobs(jobs)
    if table is not None:
        check_table(table)
    show = sys.stderr.isatty() if progress is None else progress
    outcomes, cal, cfg = calibrate_many(
        bags, factor=factor, quantile=quantile, params=params, config=_source(config, write),
        topic=topic, use_ground_truth=use_ground_truth, statistic=statistic,
        chi2_level=chi2_level, dynamics=dynamics, rule=rule, jobs=jobs, scheduler=scheduler,
        progress=Progress(show))
    rows = table_rows(outcomes, CALIBRATE_COLUMNS, row_of=lambda part: part.row)
    failed = [r['bag'] for r in rows if r['error'] is not None]
    chosen = None if cal is None else cal.threshold(rule)
    written, also = None, {}
    if write is not None and chosen is not None and not failed:
        written, also = _write(write, chosen, cfg, params=params, statistic=statistic,
                               dynamics=dynamics)
    unit = '' if cfg.statistic == 'whitened' else ' [N·m]'
    extra = write_outputs(
        rows, CALIBRATE_COLUMNS, table=table, plot=plot,
        thresholds={} if chosen is None else {f'{rule} rule over all bags': chosen},
        title=f'calibrate {len(rows)} bags: collision-free max of the statistic per bag',
        ylabel=f'collision-free max of the statistic{unit}')
    if as_json:
        data: dict[str, Any] = {'rows': rows, 'failed': failed, **extra, 'all': None}
        if cal is not None:
            data['all'] = {k: getattr(cal, k) for k in cal.__dataclass_fields__}
            data['all'].update({'bags': len(rows) - len(failed), 'rule': rule,
                                'threshold': chosen, 'written': written, 'file': write})
        stream.write(json.dumps(data, indent=2) + '\n')
        return 1 if failed else 0
    lines = [f'calibrate {len(rows)} bags',
             *format_table(rows, CALIBRATE_COLUMNS, factor=factor, quantile=quantile)]
    if cal is not None:
        text = format_calibration(cal, cfg, f'all {len(rows) - len(failed)} bags', rule,
                                  cfg.debounce_samples, where=_where(outcomes))
        lines.append(text.replace('on this bag', 'on these bags'))
    if failed:
        lines.append(f'failed      {len(failed)} of {len(rows)} bags (see their rows)'
                     + (f'; {write} not written' if write is not None else ''))
    lines += [f'{key:11s} {value}' for key, value in extra.items()]
    stream.write('\n'.join(lines) + '\n')
    if written is not None:
        stream.write(_wrote(written, also, cfg, write or ''))
    return 1 if failed else 0


def command(args: argparse.Namespace) -> int:
    """Run ``calibrate`` from parsed arguments (one bag as :func:`run`, several together)."""
    bags = expand_bags(args.bags)
    common = {'factor': args.factor, 'quantile': args.quantile, 'params': args.params,
              'config': args.config, 'write': args.write, 'rule': args.rule,
              'topic': args.topic, 'use_ground_truth': not args.keep_collisions,
              'as_json': bool(args.json), 'statistic': args.statistic,
              'chi2_level': args.chi2_level, 'dynamics': options.dynamics_options(args)}
    if (names_one_bag(args.bags, bags) and args.table is None and args.scheduler is None
            and args.plot is None):
        check_jobs(args.jobs)
        return run(bag=bags[0], **common)
    return run_many(bags, jobs=args.jobs, scheduler=args.scheduler, table=args.table,
                    plot=args.plot, progress=True if args.progress else None, **common)


#: One line for ``nullspace-collision --help``.
HELP = 'collision threshold from collision-free bags (paper rule and a quantile rule)'

#: The text above the options in ``nullspace-collision calibrate --help``.
DESCRIPTION = """\
Runs the detector pipeline over a collision-free recording and prints the paper's threshold
(factor x max ||tau_n||) beside a quantile rule (factor x the --quantile, the 99.9th percentile
by default); --write puts the chosen one into a detector parameters file. Over several bags
(paths, directories of bags, globs) the rules apply to all their collision-free samples together
(one threshold), with each bag's own figures in a table; the exit code is 1 when a bag failed
(nothing is written then).
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``calibrate`` options to its parser."""
    parser.add_argument('bags', metavar='BAG', nargs='+',
                        help='collision-free rosbag2 recording (directory or .mcap), a '
                             'directory of them, or a glob')
    parser.add_argument('--factor', type=float, default=PAPER_SAFETY_FACTOR,
                        help=f'safety factor on the statistic (default {PAPER_SAFETY_FACTOR:g}, '
                             'the paper\'s)')
    parser.add_argument('--quantile', type=float, default=DEFAULT_QUANTILE,
                        help=f'quantile level of the quantile rule (default {DEFAULT_QUANTILE:g})')
    options.add_params_option(parser)
    parser.add_argument('--config', metavar='FILE',
                        help='detector parameters file to build the pipeline from (default: '
                             'the --write file if it exists, else the shipped '
                             'config/xarm6_detector.yaml)')
    parser.add_argument('--write', metavar='PARAMS_YAML',
                        help='write the chosen threshold into this detector parameters file')
    parser.add_argument('--rule', choices=('paper', 'quantile', 'chi2'), default='paper',
                        help='which threshold --write uses (default: paper; chi2 needs the '
                             'whitened statistic)')
    parser.add_argument('--statistic', choices=('norm', 'whitened'), default=None,
                        help='calibrate this statistic (whitened: estimate noise_covariance on '
                             'the bag; --write writes it too); default: the configuration\'s')
    parser.add_argument('--chi2-level', type=float, default=CHI2_LEVEL,
                        help=f'per-sample false-alarm probability of the chi2 rule (default '
                             f'{CHI2_LEVEL:g})')
    options.add_topic_option(parser)
    parser.add_argument('--keep-collisions', action='store_true',
                        help='do not leave out samples the bag\'s ground truth marks as '
                             'collisions')
    options.add_dynamics_options(parser)
    options.add_fleet_options(parser)
    parser.add_argument('--plot', metavar='OUT.png',
                        help='several bags: draw each bag\'s collision-free max over its '
                             'start time with the threshold')
    parser.add_argument('--progress', action='store_true',
                        help='several bags: show progress on stderr even when it is not a '
                             'terminal')
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
