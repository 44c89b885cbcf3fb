# SPDX-License-Identifier: BSD-3-Clause
r"""The simulated arm's ground truth: what the hardware really is, unlike the nominal model.

The simulator drives the arm with the *true* parameters; a detector starts from the
*nominal* ones (``config/xarm6_nominal.yaml``: the URDF, datasheet torque constants, no
friction). They differ on purpose, like a real arm and its catalogue model. For the xArm 6
(the package's URDF, or any arm with its joint names ``joint1``..``joint6`` and links
``link1``..``link6``):

===========================  ===============================  ===============================
quantity                     nominal                          truth (default)
===========================  ===============================  ===============================
tool on the flange           none in the URDF                 cam-follower bracket, 0.35 kg,
                                                              CoM (0.004, -0.006, 0.038) m in
                                                              ``link_eef``
link masses                  URDF (UFACTORY type6_HT_BR2)     x (1.10, 1.04, 1.05, 0.90, 1.12,
                                                              0.88) on links 1-6 (cables,
                                                              bolts, paint, castings)
link CoMs                    URDF                             link2, link3 moved by 4-7 mm
link rotational inertia      URDF                             x (1.15, 0.85, 1.10, 0.80, 1.20,
about the CoM                                                 0.90) on links 1-6, on top of
                                                              the mass scale
armature (reflected rotor    none in the URDF                 0.3, 0.3, 0.15, 0.04, 0.04,
inertia) [kg·m²]                                              0.02 (harmonic drives: dominant
                                                              on joints 1-3)
torque constants [N·m/A]     10, 10, 6.4, 6.4, 6.4, 4.0       nominal x (1.03, 0.98, 1.03,
                                                              0.97, 1.02, 0.97)
friction                     none                             sigmoid (paper §4), plateaus
                                                              1.2, 1.1, 0.9, 0.6, 0.5, 0.35
                                                              N·m, plus a little viscous
reported current             -                                2 ms behind the reported
                                                              position (the drive's filter)
driver noise                 -                                0.02 A, 1 mA steps, float32
===========================  ===============================  ===============================

Any other serial arm (``make_truth(urdf, tip_frame=...)``, a scenario's ``truth: {urdf:,
tip_frame:}``) gets generic defaults from its URDF (:func:`generic_defaults`): torque
constants 1 (the "current" is the torque in N·m), friction plateaus of
:data:`GENERIC_PLATEAU` of each joint's effort limit with ``alpha`` = 100 s/rad, viscous
:data:`GENERIC_VISCOUS` and armature :data:`GENERIC_ARMATURE` times the effort limit, the
xArm 6's mass and inertia scales applied to the links of joints 1, 2, ... in chain order
(repeated from the start beyond six joints), no CoM shift, and the same tool, TCP offset,
delay and noise. Every entry can be given explicitly instead.

With the nominal values the collision-free null-space torque of ``paper_u_cycle``
(``v = [0, 1, 0, 0, 0, 0]``) peaks near 7 N·m, as the paper's hardware (~6 N·m); with the
true ones near 1.5 N·m (noise only).

The joint torque is

.. math::

    \tau = (M(q) + \mathrm{diag}(I_a))\ddot q + C(q, \dot q)\dot q + g(q)
           + K_\tau S (\sigma(\alpha \dot q) - \tfrac12) + b \dot q
           + J_{tcp}^T f_{manip} + J_c^T f_{coll}

with the first three terms from pinocchio's RNEA on the true model (whose ``armature`` is
:math:`I_a`), and the driver reports the current :math:`i(t) = \tau(t - d) / K_\tau` with
:math:`d` the ``current_delay``, noise and quantisation (:class:`NoiseLevels`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin

from ..arrays import FloatArray
from ..core.compensation import FrictionParameters, sigmoid_friction
from ..core.model import RobotModel
from ..exceptions import (
    ConfigError,
    DimensionMismatch,
    InvalidValue,
    NullspaceCollisionError,
    UnknownName,
)
from ..values import is_number
from .arm import link_names
from .fields import Fields
from .share import config_path

__all__ = [
    'DEFAULT_NOISE',
    'DEFAULT_TRUTH_VALUES',
    'NoiseLevels',
    'Truth',
    'arm_joints',
    'generic_defaults',
    'is_xarm6',
    'make_truth',
    'noise_levels',
    'parse_truth',
]


#: The xArm 6 joints, in URDF order.
JOINT_NAMES = ('joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6')
#: The xArm 6 links moved by them.
LINK_NAMES = ('link1', 'link2', 'link3', 'link4', 'link5', 'link6')
#: The xArm 6 flange, the default ``tip_frame``.
XARM6_TIP = 'link_eef'

#: Generic defaults (arms other than the xArm 6), per joint, times the URDF effort limit:
#: friction plateau ``K S / 2`` (the xArm 6's are 1.8-3 % of its limits) [-],
GENERIC_PLATEAU = 0.025
#: viscous coefficient [N·m·s/rad per N·m] (the xArm 6's: 0.6-1.6 %),
GENERIC_VISCOUS = 0.015
#: and armature [kg·m² per N·m] (0.2 kg·m² for a 50 N·m joint).
GENERIC_ARMATURE = 0.004
#: The sigmoid steepness of the generic defaults [s/rad].
GENERIC_ALPHA = 100.0
#: Mass and rotational-inertia scales of the links of joints 1, 2, ... (the xArm 6's).
MASS_SCALES = (1.10, 1.04, 1.05, 0.90, 1.12, 0.88)
INERTIA_SCALES = (1.15, 0.85, 1.10, 0.80, 1.20, 0.90)


@dataclass(frozen=True)
class NoiseLevels:
    """What the driver adds to the true signals (xarm_ros2, ``report_type: dev``).

    Attributes:
        position_std: joint position noise, standard deviation [rad] (encoder level).
        velocity_std: reported joint velocity noise, standard deviation [rad/s].
        current_std: motor current noise, standard deviation [A].
        current_quantum: current resolution [A] (the controller reports whole mA).
        float32: the driver sends float32 values, so reported q, dq and currents are rounded
            to float32 after noise and quantisation.
    """

    position_std: float = 2e-5
    velocity_std: float = 2e-3
    current_std: float = 0.02
    current_quantum: float = 1e-3
    float32: bool = True


#: The default driver noise.
DEFAULT_NOISE = NoiseLevels()

#: The default truth of the xArm 6, in SI units; every entry may be overridden in a
#: scenario's ``truth:`` (other arms: :func:`generic_defaults`).
DEFAULT_TRUTH_VALUES: dict[str, Any] = {
    # Torque constants [N·m/A]: the nominal ones (config/xarm6_nominal.yaml) times
    # (1.03, 0.98, 1.03, 0.97, 1.02, 0.97), as two motors of one type differ.
    'torque_constants': (10.3, 9.8, 6.592, 6.208, 6.528, 3.88),
    # Sigmoid friction (paper §4), S_i [A] with plateaus K_tau S / 2 = 1.2, 1.1, 0.9, 0.6,
    # 0.5, 0.35 N·m; alpha [s/rad]: 95 % of the plateau at about 0.03 rad/s; viscous b
    # [N·m·s/rad] adds 0.1-0.4 N·m at 0.5 rad/s.
    'friction_s': (0.233, 0.2245, 0.273, 0.193, 0.153, 0.18),
    'friction_alpha': (100.0, 100.0, 120.0, 150.0, 150.0, 150.0),
    'friction_viscous': (0.8, 0.8, 0.5, 0.3, 0.3, 0.2),
    # Motor-side rotor inertia reflected through the gear [kg·m²] (pinocchio's armature):
    # large behind the 1:100 harmonic drives of joints 1-3, small on the wrist.
    'armature': (0.3, 0.3, 0.15, 0.04, 0.04, 0.02),
    # The paper's cam-follower bracket: aluminium bracket, M8 stud and a 26 mm bearing.
    'tool_mass': 0.35,
    'tool_com': (0.004, -0.006, 0.038),
    'tool_inertia': (3.5e-4, 3.5e-4, 1.0e-4),
    # TCP: centre of the cam follower, 70 mm below the flange (known to the user too).
    'tcp_offset': (0.0, 0.0, 0.07),
    # Link inertial errors of the hardware against the URDF: mass scale, CoM shift in the
    # link frame [m], and scale of the rotational inertia about the CoM (on top of the mass
    # scale); links not listed are as in the URDF.
    'link_mass_scale': dict(zip(LINK_NAMES, MASS_SCALES, strict=True)),
    'link_com_shift': {'link2': (0.003, -0.006, 0.001), 'link3': (0.002, 0.005, -0.001)},
    'link_inertia_scale': dict(zip(LINK_NAMES, INERTIA_SCALES, strict=True)),
    # The reported current lags the reported position by the drive's current filter [s].
    'current_delay': 0.002,
}

#: The vectors of one value per joint.
JOINT_VECTORS = ('torque_constants', 'friction_s', 'friction_alpha', 'friction_viscous',
                 'armature')
#: Longest current delay accepted [s].
MAX_DELAY = 0.1


def _vector(name: str, value: ArrayLike, n: int, *, positive: bool = False,
            nonnegative: bool = False) -> FloatArray:
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise DimensionMismatch(name, f'({n},)', arr.shape)
    if not np.all(np.isfinite(arr)):
        raise InvalidValue(name, arr.tolist(), 'finite numbers')
    if positive and np.any(arr <= 0.0):
        raise InvalidValue(name, arr.tolist(), 'positive numbers')
    if nonnegative and np.any(arr < 0.0):
        raise InvalidValue(name, arr.tolist(), 'non-negative numbers')
    arr.setflags(write=False)
    return arr


def _inertia(mass: float, com: FloatArray, diagonal: FloatArray) -> pin.Inertia:
    return pin.Inertia(float(mass), np.array(com, dtype=float), np.diag(diagonal))


@dataclass(frozen=True)
class _LinkErrors:
    """The inertial errors of the links, by link name (links not named: none)."""

    mass_scale: dict[str, float]
    com_shift: dict[str, tuple[float, float, float]]
    inertia_scale: dict[str, float]


@dataclass(frozen=True, eq=False)
class Truth:
    """The true parameters of the simulated arm (read-only arrays, SI units).

    Attributes:
        joint_names: joint order of every vector.
        tip_frame: the flange frame carrying the tool and the TCP.
        torque_constants: true ``K_tau`` [N·m/A], (n,).
        friction_s: sigmoid plateau ``S_i`` [A], (n,).
        friction_alpha: sigmoid steepness ``alpha_i`` [s/rad], (n,).
        friction_viscous: viscous coefficient ``b_i`` [N·m·s/rad], (n,).
        armature: reflected rotor inertia per joint [kg·m²], (n,) (in the model's RNEA).
        current_delay: how long the reported current lags the reported position [s].
        tool_mass: mass of the tool on the flange [kg].
        tool_com: its centre of mass in ``tip_frame`` [m], (3,).
        tool_inertia: its principal moments about the CoM, ``tip_frame`` axes [kg·m²], (3,).
        tcp_offset: TCP in ``tip_frame`` [m], (3,).
        link_mass_scale: true mass / URDF mass per link (links not named: 1).
        link_com_shift: true CoM minus URDF CoM per link, link frame [m].
        link_inertia_scale: true / URDF rotational inertia about the CoM per link, on top
            of the mass scale (links not named: 1).
        noise: the driver's noise (:class:`NoiseLevels`).
        model: the true :class:`RobotModel` (URDF + link errors + tool + armature); its
            ``gravity`` is the true gravity torque and its ``inverse_dynamics`` the true
            RNEA.
        urdf: the URDF the model was built from.
    """

    joint_names: tuple[str, ...]
    tip_frame: str
    torque_constants: FloatArray
    friction_s: FloatArray
    friction_alpha: FloatArray
    friction_viscous: FloatArray
    armature: FloatArray
    current_delay: float
    tool_mass: float
    tool_com: FloatArray
    tool_inertia: FloatArray
    tcp_offset: FloatArray
    link_mass_scale: dict[str, float]
    link_com_shift: dict[str, tuple[float, float, float]]
    link_inertia_scale: dict[str, float]
    noise: NoiseLevels
    model: RobotModel
    urdf: Path
    _payload_models: dict[tuple[float, ...], RobotModel] = field(
        default_factory=dict, repr=False)

    @property
    def friction(self) -> FrictionParameters:
        """Return the true friction as the core's :class:`FrictionParameters`."""
        return FrictionParameters(self.friction_s, self.friction_alpha, self.friction_viscous)

    def friction_torque(self, dq: ArrayLike) -> FloatArray:
        """Return the true friction torque [N·m] for joint velocities ``dq`` (..., n) [rad/s]."""
        return sigmoid_friction(dq, self.torque_constants, self.friction_s,
                                self.friction_alpha, self.friction_viscous)

    def with_payload(self, mass: float, com: Sequence[float] = (0.0, 0.0, 0.0)) -> RobotModel:
        """Return the true model with an extra point-like payload on the flange.

        Args:
            mass: payload mass [kg]; ``0`` returns :attr:`model`.
            com: payload centre of mass in :attr:`tip_frame` [m].
        """
        key = (float(mass), *(float(c) for c in com))
        if key[0] == 0.0:
            return self.model
        if key not in self._payload_models:
            errors = _LinkErrors(self.link_mass_scale, self.link_com_shift,
                                 self.link_inertia_scale)
            self._payload_models[key] = _build_model(
                self.urdf, self.tip_frame, self.tcp_offset, errors, self.armature,
                [(self.tool_mass, self.tool_com, self.tool_inertia),
                 (key[0], np.array(key[1:]), np.zeros(3))])
        return self._payload_models[key]


def _plain_model(urdf: Path, tip_frame: str) -> RobotModel:
    """Return the URDF's chain to ``tip_frame`` (a ConfigError names a bad file or frame)."""
    try:
        return RobotModel.from_urdf(urdf, tip_frame)
    except UnknownName as err:
        raise InvalidValue('tip_frame', tip_frame, f'a frame of {urdf}') from err


def is_xarm6(model: RobotModel) -> bool:
    """Return whether ``model`` has the xArm 6's joints and links (then its defaults apply)."""
    return model.joint_names == JOINT_NAMES and link_names(model) == LINK_NAMES


def generic_defaults(model: RobotModel) -> dict[str, Any]:
    """Return the default truth of an arm other than the xArm 6, from its URDF.

    Torque constants 1; friction plateau ``GENERIC_PLATEAU`` x effort limit (so ``S`` =
    2 x that [A] with ``K = 1``), ``alpha`` = :data:`GENERIC_ALPHA`, viscous
    ``GENERIC_VISCOUS`` x effort limit, armature ``GENERIC_ARMATURE`` x effort limit; the
    links of joints 1, 2, ... get :data:`MASS_SCALES` and :data:`INERTIA_SCALES` in turn
    (repeated beyond six), no CoM shift; the tool, TCP, delay as for the xArm 6.

    Raises:
        InvalidValue: a joint of the chain has no positive effort limit in the URDF.
    """
    effort = np.asarray(model.effort_limit, dtype=float)
    for name, limit in zip(model.joint_names, effort, strict=True):
        if not (np.isfinite(limit) and limit > 0.0):
            raise InvalidValue(f'effort limit of {name}', float(limit),
                               'a positive URDF effort limit (the generic truth scales with '
                               'it; else give torque_constants, friction_s, '
                               'friction_viscous and armature)')
    links = link_names(model)
    cycle = range(len(links))
    return {
        **DEFAULT_TRUTH_VALUES,
        'torque_constants': tuple(np.ones(model.n)),
        'friction_s': tuple(2.0 * GENERIC_PLATEAU * effort),
        'friction_alpha': tuple(np.full(model.n, GENERIC_ALPHA)),
        'friction_viscous': tuple(GENERIC_VISCOUS * effort),
        'armature': tuple(GENERIC_ARMATURE * effort),
        'link_mass_scale': {links[i]: MASS_SCALES[i % len(MASS_SCALES)] for i in cycle},
        'link_com_shift': {},
        'link_inertia_scale': {links[i]: INERTIA_SCALES[i % len(INERTIA_SCALES)]
                               for i in cycle},
    }


def _apply_link_errors(model: pin.Model, errors: _LinkErrors) -> None:
    """Scale and shift the inertias of the links ``errors`` names, in place."""
    named = set(errors.mass_scale) | set(errors.com_shift) | set(errors.inertia_scale)
    for link in sorted(named):
        if not model.existBodyName(link):
            bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
            raise InvalidValue('link_mass_scale/link_com_shift/link_inertia_scale',
                               repr(link), f'a link of the URDF ({", ".join(bodies)})')
        frame = model.frames[model.getBodyId(link)]
        joint = frame.parentJoint
        local = frame.placement.actInv(model.inertias[joint])  # inertia in the link frame
        scale = float(errors.mass_scale.get(link, 1.0))
        rotational = scale * float(errors.inertia_scale.get(link, 1.0))
        shift = np.asarray(errors.com_shift.get(link, (0.0, 0.0, 0.0)), dtype=float)
        moved = pin.Inertia(local.mass * scale, local.lever + shift, local.inertia * rotational)
        model.inertias[joint] = frame.placement.act(moved)


def _build_model(
    urdf: Path,
    tip_frame: str,
    tcp_offset: FloatArray,
    errors: _LinkErrors,
    armature: FloatArray,
    loads: Sequence[tuple[float, FloatArray, FloatArray]],
) -> RobotModel:
    """Return the URDF chain with link errors, rigid loads on ``tip_frame`` and armature."""
    model = pin.Model(_plain_model(urdf, tip_frame).model)  # the chain only, a copy
    _apply_link_errors(model, errors)
    flange = model.frames[model.getFrameId(tip_frame)]
    for mass, com, diagonal in loads:
        if mass > 0.0:
            load = _inertia(mass, com, diagonal)
            joint = flange.parentJoint
            model.inertias[joint] = model.inertias[joint] + flange.placement.act(load)
    model.armature = np.array(armature, dtype=float)
    return RobotModel(model, tip_frame, tuple(tcp_offset), source=f'{urdf} (truth)')


def arm_joints(urdf: str | Path | None = None, tip_frame: str = XARM6_TIP) -> tuple[str, ...]:
    """Return the joints of the chain from the base to ``tip_frame`` of ``urdf``.

    Args:
        urdf: the URDF (default: the package's ``config/xarm6.urdf``).
        tip_frame: the flange frame.
    """
    path = Path(urdf) if urdf is not None else config_path('xarm6.urdf')
    return _plain_model(path, tip_frame).joint_names


def _link_errors(merged: Mapping[str, Any]) -> _LinkErrors:
    scales: dict[str, dict[str, float]] = {}
    for key in ('link_mass_scale', 'link_inertia_scale'):
        scales[key] = {str(k): float(v) for k, v in dict(merged[key]).items()}
        for link, value in scales[key].items():
            if not (np.isfinite(value) and 0.5 <= value <= 2.0):
                raise InvalidValue(f'{key}.{link}', value, 'a ratio in [0.5, 2]')
    shift: dict[str, tuple[float, float, float]] = {}
    for link, value in dict(merged['link_com_shift']).items():
        vec = _vector(f'link_com_shift.{link}', value, 3)
        if np.linalg.norm(vec) > 0.1:
            raise InvalidValue(f'link_com_shift.{link}', vec.tolist(), 'a shift within 0.1 m')
        shift[str(link)] = (float(vec[0]), float(vec[1]), float(vec[2]))
    return _LinkErrors(scales['link_mass_scale'], shift, scales['link_inertia_scale'])


def make_truth(urdf: str | Path | None = None, noise: NoiseLevels = DEFAULT_NOISE,
               tip_frame: str = XARM6_TIP, **values: Any) -> Truth:
    """Return a validated :class:`Truth`: the arm's defaults updated by ``values``.

    Args:
        urdf: the URDF of the arm (default: the package's ``config/xarm6.urdf``).
        noise: the driver's noise levels.
        tip_frame: the flange frame carrying the tool and the TCP (default ``link_eef``).
        **values: overrides of :data:`DEFAULT_TRUTH_VALUES` entries (same names and units).
            The defaults are :data:`DEFAULT_TRUTH_VALUES` for the xArm 6, else
            :func:`generic_defaults`.

    Returns:
        The truth, with its :class:`RobotModel` built.

    Raises:
        InvalidValue: an unknown entry, a non-finite, negative or out-of-range value, a
            ``tip_frame`` the URDF lacks.
        DimensionMismatch: a vector of the wrong length.
        ConfigError: the URDF is missing or unreadable.
    """
    unknown = sorted(set(values) - set(DEFAULT_TRUTH_VALUES))
    if unknown:
        raise InvalidValue('truth', unknown[0], f'one of {", ".join(DEFAULT_TRUTH_VALUES)}')
    path = Path(urdf) if urdf is not None else config_path('xarm6.urdf')
    plain = _plain_model(path, tip_frame)
    defaults = DEFAULT_TRUTH_VALUES if is_xarm6(plain) else generic_defaults(plain)
    merged = {**defaults, **values}
    n = plain.n
    mass = float(merged['tool_mass'])
    if not np.isfinite(mass) or mass < 0.0 or mass > 5.0:
        raise InvalidValue('tool_mass', mass, 'a mass in [0, 5] kg')
    tool_com = _vector('tool_com', merged['tool_com'], 3)
    if np.linalg.norm(tool_com) > 0.5:
        raise InvalidValue('tool_com', tool_com.tolist(), 'a point within 0.5 m of the flange')
    tool_inertia = _vector('tool_inertia', merged['tool_inertia'], 3,
                           nonnegative=True)
    tcp = _vector('tcp_offset', merged['tcp_offset'], 3)
    if np.linalg.norm(tcp) > 0.5:
        raise InvalidValue('tcp_offset', tcp.tolist(), 'a point within 0.5 m of the flange')
    delay = merged['current_delay']
    if not is_number(delay) or not (np.isfinite(delay) and 0.0 <= delay <= MAX_DELAY):
        raise InvalidValue('current_delay', delay, f'a delay in [0, {MAX_DELAY:g}] s')
    errors = _link_errors(merged)
    vectors = {name: _vector(name, merged[name], n,
                             positive=name in ('torque_constants', 'friction_alpha'),
                             nonnegative=True)
               for name in JOINT_VECTORS}
    model = _build_model(path, tip_frame, tcp, errors, vectors['armature'],
                         [(mass, tool_com, tool_inertia)])
    return Truth(
        joint_names=model.joint_names,
        tip_frame=tip_frame,
        torque_constants=vectors['torque_constants'],
        friction_s=vectors['friction_s'],
        friction_alpha=vectors['friction_alpha'],
        friction_viscous=vectors['friction_viscous'],
        armature=vectors['armature'],
        current_delay=float(delay),
        tool_mass=mass,
        tool_com=tool_com,
        tool_inertia=tool_inertia,
        tcp_offset=tcp,
        link_mass_scale=errors.mass_scale,
        link_com_shift=errors.com_shift,
        link_inertia_scale=errors.inertia_scale,
        noise=noise,
        model=model,
        urdf=path,
    )


def noise_levels(**values: float | bool) -> NoiseLevels:
    """Return :data:`DEFAULT_NOISE` with ``values`` replaced, validated (SI units).

    Raises:
        InvalidValue: an unknown name, or a negative or implausibly large level.
    """
    limits = {'position_std': 0.01, 'velocity_std': 0.5, 'current_std': 1.0,
              'current_quantum': 0.1}
    for name, value in values.items():
        if name == 'float32':
            if not isinstance(value, bool):
                raise InvalidValue('noise.float32', value, 'true or false')
            continue
        if name not in limits:
            raise InvalidValue('noise', name, f'one of {", ".join([*limits, "float32"])}')
        if not is_number(value) or not (np.isfinite(value) and 0.0 <= value <= limits[name]):
            raise InvalidValue(f'noise.{name}', value, f'a value in [0, {limits[name]}]')
    return replace(DEFAULT_NOISE, **values)  # type: ignore[arg-type]


def parse_truth(f: Fields) -> Truth:
    """Return the truth a scenario's ``truth`` and ``noise`` mappings describe (``f``: the top).

    Raises:
        ConfigError: a malformed entry (names the file and the key) or a refused value.
    """
    t = f.sub('truth', (*DEFAULT_TRUTH_VALUES, 'urdf', 'tip_frame'), {})
    arm: dict[str, Any] = {}
    if t.has('urdf'):
        arm['urdf'] = Path(t.string('urdf'))
        if not arm['urdf'].is_file():
            t.fail('urdf', str(arm['urdf']), 'an existing URDF file (relative to the scenario '
                   'file that names it)')
    if t.has('tip_frame'):
        arm['tip_frame'] = t.string('tip_frame')
    try:
        n = len(arm_joints(**arm))
    except NullspaceCollisionError as err:
        raise ConfigError(f'{f.source}: truth: {err}') from err
    values: dict[str, Any] = {}
    for key in JOINT_VECTORS:
        if t.has(key):
            values[key] = t.vector(key, n, low=0.0, high=1e4)
    for key in ('tool_com', 'tcp_offset', 'tool_inertia'):
        if t.has(key):
            values[key] = t.vector(key, 3, low=-0.5, high=0.5)
    if t.has('tool_mass'):
        values['tool_mass'] = t.number('tool_mass', low=0.0, high=5.0, unit='kg')
    if t.has('current_delay'):
        values['current_delay'] = t.number('current_delay', low=0.0, high=MAX_DELAY, unit='s')
    for key in ('link_mass_scale', 'link_inertia_scale', 'link_com_shift'):
        if t.has(key):
            mapping = t.raw(key)
            if not isinstance(mapping, Mapping):
                t.fail(key, mapping, 'a mapping from link name to its value')
            values[key] = {str(k): (t.check_vector(f'{key}.{k}', v, 3, low=-0.1, high=0.1,
                                                   unit='m')
                                    if key == 'link_com_shift' else
                                    t.check_number(f'{key}.{k}', v, low=0.5, high=2.0))
                           for k, v in mapping.items()}
    g = f.sub('noise', ('position_std', 'velocity_std', 'current_std', 'current_quantum',
                        'float32'), {})
    levels: dict[str, float | bool] = {}
    for key in g.data:
        levels[key] = g.boolean(key) if key == 'float32' else g.number(key, low=0.0)
    try:
        return make_truth(noise=noise_levels(**levels), **arm, **values)
    except NullspaceCollisionError as err:
        raise ConfigError(f'{f.source}: truth/noise: {err}') from err
