# SPDX-License-Identifier: BSD-3-Clause
# The collision-free counterpart of random_workspace for calibrating thresholds: the same
# motion distribution (another seed, so other postures) with no pushes and no tool presses.
# About 6 minutes. Every other value comes from random_workspace.yaml.
base: random_workspace
description: >-
  Point-to-point joint moves (1 rad/s) through 108 seeded random postures near the wrist and
  elbow singularities, with no contact; about 6 minutes, for calibration.
motion:
  random:
    count: 108
    seed: 31
pushes: null
