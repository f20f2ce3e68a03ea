name: arm-mismatch-sweep
description: >-
  Scenario 2's claim "controller 3 is the most robust" as a curve: the four task-space laws
  tracking the reach with a controller model whose per-link masses and inertias are off by
  a lognormal factor of standard deviation 0 to 30 % (10 draws per size, the same draws for
  every law).
scenario: humanoid-arm-controllers
samples: 10
seed: 7
grid:
  ctrl.law: [1, 2, 3, 4]
  ctrl.mismatch_std: [0.0, 0.1, 0.2, 0.3]
seeds: [ctrl.mismatch_seed]
metrics: [position_error_rms_m, position_error_max_m, orientation_error_rms_rad,
          joint_torque_maxabs_Nm]
