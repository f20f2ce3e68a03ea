name: arm-nullspace-sweep
description: >-
  Scenario 2 with the null-space stiffness K_ps swept over two decades (log-uniform draws)
  for each law, exact model.
scenario: humanoid-arm-controllers
samples: 8
seed: 8
grid:
  ctrl.law: [1, 2, 3, 4]
dispersions:
  ctrl.kps: {dist: log_uniform, low: 0.1, high: 10.0}
metrics: [position_error_rms_m, orientation_error_rms_rad, joint_torque_maxabs_Nm]
