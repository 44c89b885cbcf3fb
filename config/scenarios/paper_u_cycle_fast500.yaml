# SPDX-License-Identifier: BSD-3-Clause
# The paper's U cycle at 500 mm/s (fifty times the paper's speed): the same path and contact
# peaks. With 5 m/s^2 ramps only the 50 and 85 mm segments reach full speed (the 24 mm ones
# peak at 0.35 m/s, the 10 mm ones at 0.22 m/s); the joints reach 1.8 rad/s, the gauge force
# ramps at up to 3500 N/s, and the inertial torques dominate what quasi-static compensation
# leaves. One cycle lasts 1.68 s. Every other value comes from paper_u_cycle.yaml.
base: paper_u_cycle
description: >-
  The U cycle at 500 mm/s (5 m/s^2 ramps): same path and force peaks as paper_u_cycle.
cycles: 16
motion:
  speed: 0.500          # [m/s]
  acceleration: 5.0     # [m/s^2]
  jerk: 100.0         # [m/s^3]: the acceleration ramps over 50 ms (S-curve)
