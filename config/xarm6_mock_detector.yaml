# SPDX-License-Identifier: BSD-3-Clause
# Detector parameters for the simulated xArm 6 that `mock_xarm` streams: the mock's identified
# compensation and a threshold calibrated on a collision-free simulated run, so that
#
#   mock_xarm --ros-args -r __ns:=/xarm &
#   detector --ros-args --params-file config/xarm6_mock_detector.yaml \
#     -r joint_states:=/xarm/joint_states
#
# detects the mock's collisions with nothing computed at start-up (`demo` uses this file).
# The compensation comes from `identify` on the shipped identification bags
# (config/identified/xarm6_mock.yaml, see bags/README.md); the threshold is the paper's rule,
# 1.2 x max ||tau_n||, on a collision-free run of the U cycle with another seed than the
# demo's (the collision samples, marked by the simulator's ground truth, left out).
# Regenerate the threshold line with:
#
#   nullspace-collision simulate paper_u_cycle --seed 1000 --bag /tmp/mock_calibration
#   nullspace-collision calibrate /tmp/mock_calibration --config config/xarm6_mock_detector.yaml \
#     --write config/xarm6_mock_detector.yaml
#
# Every other line is the real-arm file config/xarm6_detector.yaml with the identified
# compensation switched on.
/**:
  ros__parameters:
    # Kinematics, joint limits and link inertials of the xArm 6 (UFACTORY xarm_description,
    # BSD-3; see the header of the URDF). package:// resolves through the installed package.
    robot_description_file: package://nullspace_collision/config/xarm6.urdf
    # The frame the tool is bolted to: the xArm 6 flange.
    tip_frame: link_eef
    # TCP in the flange frame [m]. NOMINAL: the centre of the paper's cam-follower tool, 70 mm
    # out along the flange z axis (as in config/xarm6_nominal.yaml). Measure your tool's.
    tcp_offset: [0.0, 0.0, 0.07]
    # The arm's joints as xarm_ros2 names them in joint_states (add the prefix if you launch
    # the driver with one). Matched by name; gripper joints in the same message are ignored.
    joint_names: [joint1, joint2, joint3, joint4, joint5, joint6]
    # Limited task space V, flattened m x 6, each row [fx fy fz mx my mz]: tool forces along
    # these directions are the task and never raise a collision. The paper's experiment
    # presses the tool along base y: v = [0, 1, 0, 0, 0, 0] (Okabe and Honda 2026, §4).
    # A screwing task would be [0, 0, 1, 0, 0, 0,  0, 0, 0, 0, 0, 1] with task_frame: tool.
    task_directions: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    # Axes of task_directions: base (fixed) or tool (rotating with the TCP).
    task_frame: base
    # Collision threshold sigma on ||tau_n|| [N·m]: the paper's rule, 1.2 x the largest norm
    # of the collision-free calibration run (the command in the header writes this line).
    threshold: 1.949
    # joint_states.effort holds motor currents [A]; torque = torque_constants x current.
    effort_unit: current
    # Motor torque constants seen at the joint [N·m/A]. NOMINAL: UFACTORY publishes no
    # per-joint values; these map the URDF effort limits (50, 50, 32, 32, 32, 20 N·m) to 5 A.
    # Identification replaces them (with gravity_compensation: identified they come from the
    # gravity_parameters file and these are not used).
    torque_constants: [10.0, 10.0, 6.4, 6.4, 6.4, 4.0]
    # Gravity torque from the URDF inertials (no tool mass). With identified parameters:
    #   gravity_compensation: identified
    #   gravity_parameters: package://nullspace_collision/config/identified/<your arm>.yaml
    gravity_compensation: identified
    gravity_parameters: package://nullspace_collision/config/identified/xarm6_mock.yaml
    # Sigmoid friction K_tau S (1/(1+exp(-alpha dq)) - 1/2) per joint (paper §4): S [A],
    # alpha [s/rad]. Off until identified (the identified file carries its own).
    friction_compensation: true
    friction_s: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    friction_alpha: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # Samples in a row above the threshold before a collision is flagged (1: the paper's
    # immediate decision, 10 ms at the driver's 100 Hz).
    debounce_samples: 1
    # Hold a flagged collision until the ~/reset service (std_srvs/Trigger) is called.
    latch: false
    # joint_states older than this [s] are stale: ERROR diagnostic and, with fail_safe,
    # ~/collision true. 0.1 s is ten missed samples at 100 Hz.
    stale_timeout: 0.1
    # Report a collision while the input is stale or invalid (the detector cannot vouch for
    # the arm then). Set false only if another channel covers a silent driver.
    fail_safe: true
    # Projector gain above which a posture is "degraded" (near a singularity) and the
    # threshold is raised by gain / gain_limit. Working postures with the tool down: 1.3-3.
    gain_limit: 5.0
    # Diagnostics warn when the input rate drops below this [Hz] (the driver sends 100 Hz).
    min_rate: 50.0
