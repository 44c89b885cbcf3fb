# SPDX-License-Identifier: BSD-3-Clause
# The paper's U cycle at 250 mm/s: the same path and contact peaks; the short segments
# (10 mm, 24 mm) never reach full speed with 2.5 m/s^2 ramps. Every other value comes from
# paper_u_cycle.yaml.
base: paper_u_cycle
description: >-
  The U cycle at 250 mm/s (2.5 m/s^2 ramps): same path and force peaks as paper_u_cycle.
cycles: 8
motion:
  speed: 0.250          # [m/s]
  acceleration: 2.5     # [m/s^2]
  jerk: 50.0          # [m/s^3]: the acceleration ramps over 50 ms (S-curve)
