# SPDX-License-Identifier: BSD-3-Clause
# Dynamic identification (identify --dynamics): the optimised excitation trajectory of
# config/excitation/xarm6_100hz.csv (a finite Fourier series per joint, 10 s period, peak joint
# speeds 1.55 rad/s and accelerations up to 4.4 rad/s^2, from rest at the tool-down home to
# rest there; written by `nullspace-collision excitation`), played for six periods. The
# identification averages the periods (the recording's own period is found from the data).
description: >-
  The optimised excitation trajectory (10 s period, six periods) for dynamic identification:
  inertial parameters, rotor inertias and friction.
rate_hz: 100
cycles: 6
loop: true
motion:
  type: trajectory
  file: ../excitation/xarm6_100hz.csv
