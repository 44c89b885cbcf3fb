# SPDX-License-Identifier: BSD-3-Clause
r"""The paper's identification (Okabe and Honda 2026, §4): friction, torque constants, gravity.

Everything here works on arrays of a recording (leading time axis, model joint order, SI
units); reading bags and files is done elsewhere. The three steps, in the order that works
when all three are unknown:

1. **Friction** (:func:`identify_friction`), in current units, from per-joint sinusoids. The
   paper subtracts the mean current as the gravity offset; that is exact only where gravity
   does not change along the motion (joint 1), so the offset here is *per posture*: the rows of
   the base gravity regressor :math:`Y_{b,i}(q)` with free coefficients (or, with
   ``offset='mean'``, the paper's mean per motion segment). Then the paper's two steps: the
   plateau :math:`S_i` by least squares on high-velocity samples, and :math:`\alpha_i` by
   linear least squares on the logit of the normalised current,
   :math:`\mathrm{logit}(i_f/S_i + 1/2) = \alpha_i \dot q_i`; finally both are refined
   together (variable projection: for a given :math:`\alpha_i` everything else is linear).
   It needs no torque constant and no gravity parameters.
2. **Torque constants** (:func:`identify_torque_constants`) from static postures with known
   payloads: the torque a payload of mass :math:`m` at :math:`c` adds is
   :math:`\Delta\tau = J_c^T [0, 0, m g_0]^T` (kinematics only), so
   :math:`K_{\tau i} = \Delta\tau_i / \Delta i_i`, by least squares over postures with a
   per-posture offset (the arm's own gravity and the static friction cancel). It needs neither
   friction nor gravity parameters.
3. **Gravity** base parameters (:func:`identify_gravity`) by linear least squares,
   :math:`K_\tau (i - i_f(\dot q)) = Y_b(q)\theta_b`, from slow motion, excluding samples near a
   velocity reversal. It needs the torque constants: in current units the rows of
   :math:`Y_b\theta_b` are scaled by different unknown :math:`1/K_{\tau i}`, which a shared
   :math:`\theta_b` cannot absorb, and a global scale of :math:`K_\tau` and :math:`\theta_b`
   together is not observable from gravity at all. The paper's order (gravity before torque
   constants) therefore needs nominal constants and a second pass; this order needs none.

Each fit reports estimates with standard errors, the condition number of its regression
(columns scaled to unit norm), R² and the RMS residual. Data that cannot determine the
parameters (a joint that never moves, too few postures, a payload that loads no joint) raises
:class:`~nullspace_collision.exceptions.InvalidValue` saying what motion is missing.

A fourth step for the dynamic detector, :func:`identify_dynamics` (:mod:`.dynamics`), fits the
base inertial parameters of :math:`M(q)`, :math:`C(q, \dot q)`, :math:`g(q)`, the rotor
inertias (armatures) and the friction in one weighted least squares from a fast, preferably
periodic excitation (:mod:`.dynamic_model` holds the regressor and the equivalent model).

One module per step (:mod:`.friction`, :mod:`.torque_constants`, :mod:`.gravity`) and what
they share: :mod:`.regression` (the least squares and :class:`Regression`) and :mod:`.signals`
(input checks, the offline derivative, where joints move). The public names are re-exported
here.
"""

from __future__ import annotations

from .dynamic_model import (
    DYNAMIC_REGRESSOR,
    DynamicBasis,
    dynamic_regressor,
    equivalent_model,
    friction_regressor,
)
from .dynamics import (
    DynamicFit,
    DynamicValidation,
    Excitation,
    excitation,
    identify_dynamics,
    validate_dynamics,
)
from .friction import FrictionFit, JointFrictionFit, identify_friction
from .gravity import GravityFit, identify_gravity
from .regression import MAX_CONDITION, Regression, finite_or_none
from .signals import (
    active_motion,
    detect_period,
    dynamic_torque,
    reversal_mask,
    smoothed_derivative,
)
from .torque_constants import (
    TorqueConstantFit,
    identify_torque_constants,
    payload_torque,
    posture_labels,
)

__all__ = [
    'DYNAMIC_REGRESSOR',
    'MAX_CONDITION',
    'DynamicBasis',
    'DynamicFit',
    'DynamicValidation',
    'Excitation',
    'FrictionFit',
    'GravityFit',
    'JointFrictionFit',
    'Regression',
    'TorqueConstantFit',
    'active_motion',
    'detect_period',
    'dynamic_regressor',
    'dynamic_torque',
    'equivalent_model',
    'excitation',
    'finite_or_none',
    'friction_regressor',
    'identify_dynamics',
    'identify_friction',
    'identify_gravity',
    'identify_torque_constants',
    'payload_torque',
    'posture_labels',
    'reversal_mask',
    'smoothed_derivative',
    'validate_dynamics',
]
