name: table5-indirect
description: >-
  The indirect (kinematic) visual-servoing baseline of Table 5 under the same camera noise
  and seeds as table5-direct (same campaign seed and seed keys in the same order, so sample
  i sees the same camera noise). The indirect servo has no dynamic model, so only the
  camera seed matters.
scenario: humanoid-visual-servoing-indirect
set: [cam.noise_std=4, cam.blur_sigma=0.8]
samples: 20
seed: 2026
seeds: [cam.seed]
metrics: [mean_tracking_error_m, max_tracking_error_m, final_grasp_error_m,
          final_grasp_error_rad]
