# SPDX-License-Identifier: BSD-3-Clause
r"""The simulated xArm 6's ground truth: what the hardware really is, unlike the nominal model.

The simulator drives the arm with the *true* parameters; a detector starts from the
*nominal* ones (``config/xarm6_nominal.yaml``: the URDF, datasheet torque constants, no
friction). They differ on purpose, like a real arm and its catalogue model:

===========================  ===============================  ===============================
quantity                     nominal                          truth (default)
===========================  ===============================  ===============================
tool on the flange           none in the URDF                 cam-follower bracket, 0.35 kg,
                                                              CoM (0.004, -0.006, 0.038) m in
                                                              ``link_eef``
link inertials               URDF (UFACTORY type6_HT_BR2)     link2 +4 %, link3 +5 % mass,
                                                              CoMs moved by 4-7 mm (cables,
                                                              bolts, paint)
torque constants [N·m/A]     10, 10, 6.4, 6.4, 6.4, 4.0       nominal x (1.03, 0.98, 1.03,
                                                              0.97, 1.02, 0.97)
friction                     none                             sigmoid (paper §4), plateaus
                                                              1.2, 1.1, 0.9, 0.6, 0.5, 0.35
                                                              N·m, plus a little viscous
driver noise                 -                                0.02 A, 1 mA steps, float32
===========================  ===============================  ===============================

With the nominal values the collision-free null-space torque of ``paper_u_cycle``
(``v = [0, 1, 0, 0, 0, 0]``) peaks near 7 N·m, as the paper's hardware (~6 N·m); with the
true ones near 1.5 N·m (noise only).

The joint torque is

.. math::

    \tau = M(q)\ddot q + C(q, \dot q)\dot q + g(q)
           + K_\tau S (\sigma(\alpha \dot q) - \tfrac12) + b \dot q
           + J_{tcp}^T f_{manip} + J_c^T f_{coll}

with the first three terms from pinocchio's RNEA on the true model, and the driver reports
the current :math:`i = \tau / K_\tau` with noise and quantisation (:class:`NoiseLevels`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
import pinocchio as pin

from ..arrays import FloatArray
from ..core.compensation import FrictionParameters, sigmoid_friction
from ..core.model import GRAVITY, RobotModel
from ..exceptions import DimensionMismatch, InvalidValue
from ..values import is_number
from .share import config_path

__all__ = [
    'DEFAULT_NOISE',
    'DEFAULT_TRUTH_VALUES',
    'NoiseLevels',
    'Truth',
    'make_truth',
    'noise_levels',
]


#: The xArm 6 joints, in URDF order.
JOINT_NAMES = ('joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6')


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

#: The default truth, in SI units; every entry may be overridden in a scenario's ``truth:``.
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
    # The paper's cam-follower bracket: aluminium bracket, M8 stud and a 26 mm bearing.
    'tool_mass': 0.35,
    'tool_com': (0.004, -0.006, 0.038),
    'tool_inertia': (3.5e-4, 3.5e-4, 1.0e-4),
    # TCP: centre of the cam follower, 70 mm below the flange (known to the user too).
    'tcp_offset': (0.0, 0.0, 0.07),
    # Link inertial errors of the hardware against the URDF: mass scale and CoM shift in
    # the link frame [m]; links not listed are as in the URDF.
    'link_mass_scale': {'link2': 1.04, 'link3': 1.05},
    'link_com_shift': {'link2': (0.003, -0.006, 0.001), 'link3': (0.002, 0.005, -0.001)},
}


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


@dataclass(frozen=True, eq=False)
class Truth:
    """The true parameters of the simulated arm (read-only arrays, SI units).

    Attributes:
        joint_names: joint order of every vector.
        torque_constants: true ``K_tau`` [N·m/A], (n,).
        friction_s: sigmoid plateau ``S_i`` [A], (n,).
        friction_alpha: sigmoid steepness ``alpha_i`` [s/rad], (n,).
        friction_viscous: viscous coefficient ``b_i`` [N·m·s/rad], (n,).
        tool_mass: mass of the tool on the flange [kg].
        tool_com: its centre of mass in ``link_eef`` [m], (3,).
        tool_inertia: its principal moments about the CoM, ``link_eef`` axes [kg·m²], (3,).
        tcp_offset: TCP in ``link_eef`` [m], (3,).
        link_mass_scale: true mass / URDF mass per link (links not named: 1).
        link_com_shift: true CoM minus URDF CoM per link, link frame [m].
        noise: the driver's noise (:class:`NoiseLevels`).
        model: the true :class:`RobotModel` (URDF + link errors + tool); its ``gravity`` is
            the true gravity torque and its ``inverse_dynamics`` the true RNEA.
        urdf: the URDF the model was built from.
    """

    joint_names: tuple[str, ...]
    torque_constants: FloatArray
    friction_s: FloatArray
    friction_alpha: FloatArray
    friction_viscous: FloatArray
    tool_mass: float
    tool_com: FloatArray
    tool_inertia: FloatArray
    tcp_offset: FloatArray
    link_mass_scale: dict[str, float]
    link_com_shift: dict[str, tuple[float, float, float]]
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
            com: payload centre of mass in ``link_eef`` [m].
        """
        key = (float(mass), *(float(c) for c in com))
        if key[0] == 0.0:
            return self.model
        if key not in self._payload_models:
            self._payload_models[key] = _build_model(
                self.urdf, self.tcp_offset, self.link_mass_scale, self.link_com_shift,
                [(self.tool_mass, self.tool_com, self.tool_inertia),
                 (key[0], np.array(key[1:]), np.zeros(3))])
        return self._payload_models[key]


def _build_model(
    urdf: Path,
    tcp_offset: FloatArray,
    mass_scale: dict[str, float],
    com_shift: dict[str, tuple[float, float, float]],
    loads: Sequence[tuple[float, FloatArray, FloatArray]],
) -> RobotModel:
    """Return the URDF model with link errors and rigid loads on ``link_eef``."""
    model = pin.buildModelFromUrdf(str(urdf))
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    for link in sorted(set(mass_scale) | set(com_shift)):
        if not model.existBodyName(link):
            bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
            raise InvalidValue('link_mass_scale/link_com_shift', repr(link),
                               f'a link of the URDF ({", ".join(bodies)})')
        frame = model.frames[model.getBodyId(link)]
        joint = frame.parentJoint
        local = frame.placement.actInv(model.inertias[joint])  # inertia in the link frame
        scale = float(mass_scale.get(link, 1.0))
        shift = np.asarray(com_shift.get(link, (0.0, 0.0, 0.0)), dtype=float)
        moved = pin.Inertia(local.mass * scale, local.lever + shift, local.inertia * scale)
        model.inertias[joint] = frame.placement.act(moved)
    flange = model.frames[model.getFrameId('link_eef')]
    for mass, com, diagonal in loads:
        if mass > 0.0:
            load = _inertia(mass, com, diagonal)
            joint = flange.parentJoint
            model.inertias[joint] = model.inertias[joint] + flange.placement.act(load)
    return RobotModel(model, 'link_eef', tuple(tcp_offset), source=f'{urdf} (truth)')


def make_truth(urdf: str | Path | None = None, noise: NoiseLevels = DEFAULT_NOISE,
               **values: Any) -> Truth:
    """Return a validated :class:`Truth`: :data:`DEFAULT_TRUTH_VALUES` updated by ``values``.

    Args:
        urdf: the URDF of the arm (default: the package's ``config/xarm6.urdf``).
        noise: the driver's noise levels.
        **values: overrides of :data:`DEFAULT_TRUTH_VALUES` entries (same names and units).

    Returns:
        The truth, with its :class:`RobotModel` built.

    Raises:
        InvalidValue: an unknown entry, a non-finite, negative or out-of-range value.
        DimensionMismatch: a vector of the wrong length.
    """
    unknown = sorted(set(values) - set(DEFAULT_TRUTH_VALUES))
    if unknown:
        raise InvalidValue('truth', unknown[0], f'one of {", ".join(DEFAULT_TRUTH_VALUES)}')
    merged = {**DEFAULT_TRUTH_VALUES, **values}
    path = Path(urdf) if urdf is not None else config_path('xarm6.urdf')
    n = len(JOINT_NAMES)
    mass = float(merged['tool_mass'])
    if not np.isfinite(mass) or mass < 0.0 or mass > 5.0:
        raise InvalidValue('tool_mass', mass, 'a mass in [0, 5] kg (the xArm 6 payload)')
    tool_com = _vector('tool_com', merged['tool_com'], 3)
    if np.linalg.norm(tool_com) > 0.5:
        raise InvalidValue('tool_com', tool_com.tolist(), 'a point within 0.5 m of the flange')
    tool_inertia = _vector('tool_inertia', merged['tool_inertia'], 3,
                           nonnegative=True)
    tcp = _vector('tcp_offset', merged['tcp_offset'], 3)
    if np.linalg.norm(tcp) > 0.5:
        raise InvalidValue('tcp_offset', tcp.tolist(), 'a point within 0.5 m of the flange')
    scale = {str(k): float(v) for k, v in dict(merged['link_mass_scale']).items()}
    for link, value in scale.items():
        if not 0.5 <= value <= 2.0:
            raise InvalidValue(f'link_mass_scale.{link}', value, 'a mass ratio in [0.5, 2]')
    shift: dict[str, tuple[float, float, float]] = {}
    for link, value in dict(merged['link_com_shift']).items():
        vec = _vector(f'link_com_shift.{link}', value, 3)
        if np.linalg.norm(vec) > 0.1:
            raise InvalidValue(f'link_com_shift.{link}', vec.tolist(), 'a shift within 0.1 m')
        shift[str(link)] = (float(vec[0]), float(vec[1]), float(vec[2]))
    model = _build_model(path, tcp, scale, shift, [(mass, tool_com, tool_inertia)])
    if model.joint_names != JOINT_NAMES:
        raise InvalidValue('urdf', str(path), f'an xArm 6 with joints {", ".join(JOINT_NAMES)}')
    return Truth(
        joint_names=model.joint_names,
        torque_constants=_vector('torque_constants', merged['torque_constants'], n,
                                 positive=True),
        friction_s=_vector('friction_s', merged['friction_s'], n, nonnegative=True),
        friction_alpha=_vector('friction_alpha', merged['friction_alpha'], n,
                               positive=True),
        friction_viscous=_vector('friction_viscous', merged['friction_viscous'], n,
                                 nonnegative=True),
        tool_mass=mass,
        tool_com=tool_com,
        tool_inertia=tool_inertia,
        tcp_offset=tcp,
        link_mass_scale=scale,
        link_com_shift=shift,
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
