# SPDX-License-Identifier: BSD-3-Clause
# A pick-and-place cycle at the speeds arms really move, with a slow tool press in the middle.
#
# Motion: synchronous joint-space moves (set_servo_angle) at up to 1.8 rad/s with 8 rad/s^2
# ramps, jerk-limited (each ramp of the acceleration takes 50 ms), tool down throughout: from
# home (TCP at (0.39, 0, 0.34) m) to above the pick station, down to pick (TCP at (0.31, 0.39,
# 0.12) m), up, to the press station (TCP at (0, 0.37, 0.27) m), to above the place station,
# down to place (TCP at (0.31, -0.39, 0.12) m), up, and home. The arm rests 0.3 s above a station, 0.5 s at pick, place and home, and
# 4 s at the press station. Command No. k is the move to posture k and the rest there
# (No.5: the press station). One cycle lasts 12.4 s; the joints reach 1.8 rad/s and 8 rad/s^2
# and at most 80 % of the URDF effort limits (joint 3, during the press).
#
# Contact: while the arm rests at the press station the tool presses along the paper's task
# direction v = base +y: a manipulation force at the TCP that rises over 0.75 s to 40 N,
# holds and falls (raised-cosine ramps), from 4.25 s to 7.25 s. No collision: for collisions
# during the fast moves use nullspace_collision.sim.step_collision(..., scenario=
# 'pick_and_place'), e.g. a 20 N step on link6 at 8.3 s (the move to the place station).
description: >-
  Joint-space pick-and-place moves at up to 1.8 rad/s and 8 rad/s^2 between a pick, a press
  and a place station; at the press station the tool presses 40 N along base +y (ramped,
  3 s) while the arm rests. 12.4 s per cycle.
rate_hz: 100
cycles: 5
loop: true
motion:
  type: postures
  joint_speed: 1.8          # [rad/s]
  joint_acceleration: 8.0   # [rad/s^2]
  joint_jerk: 160.0         # [rad/s^3]: the acceleration ramps over 50 ms (S-curve)
  dwell: 0.3                # rest above a station [s]
  postures:                 # [rad]
    - {q: [0.0, -0.3, -0.9, 0.0, 1.2, 0.0], dwell: 0.5}         # 1 home
    - [0.9, 0.1, -1.1, 0.0, 1.0, 0.9]                            # 2 above pick
    - {q: [0.9, 0.35, -1.0, 0.0, 0.65, 0.9], dwell: 0.5}        # 3 pick
    - [0.9, 0.1, -1.1, 0.0, 1.0, 0.9]                            # 4 above pick
    - {q: [1.5708, -0.3, -0.7, 0.0, 1.0, 1.5708], dwell: 4.0}   # 5 press station
    - [-0.9, 0.1, -1.1, 0.0, 1.0, -0.9]                          # 6 above place
    - {q: [-0.9, 0.35, -1.0, 0.0, 0.65, -0.9], dwell: 0.5}      # 7 place
    - [-0.9, 0.1, -1.1, 0.0, 1.0, -0.9]                          # 8 above place
contacts:
  - name: tool_press
    kind: manipulation      # at the TCP
    force: [0.0, 40.0, 0.0] # the tool pushes along base +y [N]
    start: 4.25             # [s], the arm rests at the press station from 3.96 to 7.95 s
    duration: 3.0           # [s]
    ramp: 0.75              # raised-cosine rise and fall [s]
