# SPDX-License-Identifier: BSD-3-Clause
# pick_and_place without the tool press: the same fast joint moves and rests, no contact at
# all. The held-out trajectory of the dynamic identification (identify --dynamics ...
# --validate) and a collision-free calibration run at speed.
base: pick_and_place
description: >-
  The pick-and-place moves (1.8 rad/s, 8 rad/s^2, jerk-limited) with no contact: held-out
  validation of identified dynamics, collision-free calibration.
contacts: []
