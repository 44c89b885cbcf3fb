# SPDX-License-Identifier: BSD-3-Clause
# The paper's U cycle at 100 mm/s (ten times the paper's speed): the same path and contact
# peaks, the force ramps ten times faster (1000 N/s) and the inertial torques are no longer
# negligible. Every other value comes from paper_u_cycle.yaml.
base: paper_u_cycle
description: >-
  The U cycle at 100 mm/s (1 m/s^2 ramps): same path and force peaks as paper_u_cycle.
cycles: 4
motion:
  speed: 0.100          # [m/s]
  acceleration: 1.0     # [m/s^2]
  jerk: 20.0          # [m/s^3]: the acceleration ramps over 50 ms (S-curve)
