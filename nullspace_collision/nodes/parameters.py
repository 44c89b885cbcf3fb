# SPDX-License-Identifier: BSD-3-Clause
"""The detector's ROS parameters, derived from the one declaration in :mod:`..config`.

Descriptors (description with the unit, accepted values, range, read-only for what cannot
change live) are made from :data:`~nullspace_collision.config.PARAMETERS`; the values are
validated by the loader, :meth:`~nullspace_collision.config.DetectorConfig.from_mapping`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..config import (
    LIVE_PARAMETERS,
    PARAMETERS,
    SPECS,
    DetectorConfig,
    ParameterSpec,
    unknown_parameters,
)
from .overrides import parameter_overrides

__all__ = [
    'declare_detector_parameters',
    'descriptor',
    'live_changes',
    'read_detector_config',
]


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """Return the ROS descriptor of the parameter ``spec`` declares."""
    # Dynamic typing for every parameter: a value of the wrong type reaches the loader, whose
    # refusal names the parameter and the value (rclpy's own type check names neither).
    out = ParameterDescriptor(description=spec.ros_description(),
                              additional_constraints=spec.expected(),
                              read_only=not spec.live, dynamic_typing=True)
    low, high = spec.number.low, spec.number.high
    if spec.kind == 'float' and low is not None and high is not None:
        out.floating_point_range = [FloatingPointRange(
            from_value=float(low), to_value=float(high), step=0.0)]
    if spec.kind == 'int' and low is not None and high is not None:
        out.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return out


def _ros_value(spec: ParameterSpec, value: Any) -> Any:
    if spec.kind == 'floats':
        return [float(v) for v in value] or None  # an empty list is "not set"
    if spec.kind == 'strs':
        return [str(v) for v in value]
    if spec.kind == 'float':
        return float(value)
    return value


def declare_detector_parameters(node: Node, config: DetectorConfig) -> None:
    """Declare every detector parameter on ``node`` with ``config``'s values and descriptors.

    Overrides are ignored: ``config`` was already built from them (see :func:`main`).
    """
    values = config.to_parameters()
    for spec in PARAMETERS:
        node.declare_parameter(spec.name, _ros_value(spec, values[spec.name]),
                               descriptor(spec), ignore_override=True)


def read_detector_config(
    context: Context | None = None, node_name: str = 'detector', namespace: str | None = None
) -> tuple[DetectorConfig, list[str]]:
    """Return the configuration the ROS arguments of ``context`` give, and unknown names.

    A short-lived node of the same name (so that ``__node`` remapping and per-node sections
    of a params file apply) collects the parameter overrides; the loader validates them.

    Raises:
        ConfigError, InvalidValue: a bad parameter (names it and the value).
    """
    values = parameter_overrides(node_name, namespace, context)
    config = DetectorConfig.from_mapping(values, source='ROS parameters', strict=False)
    return config, unknown_parameters(values)


def live_changes(parameters: Sequence[Parameter]) -> dict[str, Any] | str:
    """Return the detector parameters a set-parameters request changes, or why it is refused.

    Parameters that are not the detector's (``use_sim_time``...) are left to rclpy; a
    read-only one refuses the whole request. An unset list (None) is the empty list.

    Returns:
        Parameter name to new value, or the reason for the refusal.
    """
    changes: dict[str, Any] = {}
    for parameter in parameters:
        if parameter.name not in SPECS:
            continue
        if parameter.name not in LIVE_PARAMETERS:
            return f'{parameter.name} is read-only: restart the node to change it'
        value = parameter.value
        changes[parameter.name] = [] if value is None else value
    return changes
