# SPDX-License-Identifier: BSD-3-Clause
# Random point-to-point joint moves through the whole workspace, with people pushing the arm.
#
# Motion: from a tool-down home the arm moves to 125 seeded random postures and back, each
# move synchronous in joint space at up to 1 rad/s (2 rad/s^2 ramps) with a 0.5 s rest at
# each posture, as a pick-and-place cobot program does. A quarter of the postures draw
# joint5 within 0.1 rad of 0 (the wrist: joints 4 and 6 nearly aligned) and a fifth draw
# joint3 within 0.1 rad of -2.733 (the elbow stretched: forearm in line with the upper arm,
# atan2 of the URDF's joint3 and joint4 origins), so the arm rests near, and moves through,
# the wrist and elbow singularities. Draws whose move would bring the wrist or the TCP within
# 5 cm of the base plane are redrawn. One cycle lasts about 7 minutes.
#
# Pushes: 100 hand pushes per cycle, 10 to 60 N, 0.3 to 1.5 s long with 0.1 to 0.3 s
# raised-cosine ramps, anywhere on links 2 to 6 (a capsule per link, sized like the xArm 6's
# housings), the arm exerting the force outward from its surface. Ten tool presses along the
# task direction (base -z, 10 to 40 N, 1 to 2 s) at the TCP are manipulation forces, not
# collisions. nullspace_collision.sim.pushes documents how the events are drawn.
description: >-
  Point-to-point joint moves (1 rad/s) through 125 seeded random postures, near the wrist and
  elbow singularities, with 100 seeded hand pushes (10-60 N, 0.3-1.5 s) on links 2-6 and ten
  tool presses along base -z; about 7 minutes.
rate_hz: 100
cycles: 1
loop: true
motion:
  type: postures
  joint_speed: 1.0          # [rad/s]
  joint_acceleration: 2.0   # [rad/s^2]
  dwell: 0.5                # rest at each posture [s]
  postures:
    - [0.0, -0.3, -0.9, 0.0, 1.2, 0.0]   # home: tool down in front of the base [rad]
  random:
    count: 125
    seed: 21
    centre: [0.0, -0.2, -1.2, 0.0, 0.6, 0.0]   # [rad]
    spread: [2.0, 0.9, 1.0, 2.0, 1.3, 2.0]     # [rad]
    near:
      - {joint: joint5, value: 0.0, spread: 0.1, fraction: 0.25}     # wrist singularity
      - {joint: joint3, value: -2.733, spread: 0.1, fraction: 0.2}   # elbow stretched
pushes:
  count: 100
  seed: 22
  force: [10.0, 60.0]       # peak [N]
  duration: [0.3, 1.5]      # [s]
  ramp: [0.1, 0.3]          # rise and fall [s]
  links:                    # capsules in link axes [m]
    link2: {from: [0.0, -0.04, 0.0], to: [0.0535, -0.2845, 0.0], radius: 0.05}   # upper arm
    link3: {from: [0.0, 0.0, 0.0], to: [0.0775, 0.08, 0.0], radius: 0.055}       # elbow
    link4: {from: [0.0, 0.0, -0.26], to: [0.0, 0.0, -0.05], radius: 0.045}       # forearm
    link5: {from: [0.0, 0.0, 0.0], to: [0.076, 0.097, 0.0], radius: 0.045}       # wrist
    link6: {from: [0.0, 0.0, -0.03], to: [0.0, 0.0, 0.04], radius: 0.04}         # flange, tool
  press:
    count: 10
    force: [10.0, 40.0]     # [N]
    duration: [1.0, 2.0]    # [s]
    direction: [0.0, 0.0, -1.0]   # the tool presses down (base -z)
