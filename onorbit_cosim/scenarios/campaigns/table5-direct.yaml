name: table5-direct
description: >-
  Paper Table 5 as a distribution: direct position-based visual servoing with each of the
  four Table 1 laws, a noisy camera (4 grey levels of pixel noise, 0.8 px blur, a new noise seed per sample) and a mismatched
  controller model (per-link lognormal mass and inertia errors of std 0.2, a new draw per sample).
  Sample i uses the same camera-noise and mismatch seeds for every law (paired runs); the
  indirect baseline (table5-indirect) uses the same seeds. Report with
  `onorbit-cosim campaign report table5-direct.yaml`: mean tracking error per law with its
  95 % interval; laws are ranked only where intervals do not overlap.
scenario: humanoid-visual-servoing
set: [cam.noise_std=4, cam.blur_sigma=0.8, ctrl.mismatch_std=0.2]   # as the Scenario 3 chapter
samples: 20
seed: 2026
grid:
  ctrl.law: [1, 2, 3, 4]
seeds: [cam.seed, ctrl.mismatch_seed]
metrics: [mean_tracking_error_m, max_tracking_error_m, final_grasp_error_m,
          final_grasp_error_rad]
