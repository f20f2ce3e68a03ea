name: humanoid-visual-servoing
description: >-
  Scenario 3 (paper Sections 4.4 and 5.3, Figs. 6 and 14-16, Table 5): direct
  position-based visual servoing. The free-floating humanoid (models/humanoid) grasps the
  ISS handrail (models/iss_handrail, a second free body) with its left hand. The head
  camera (30 Hz, 640x480, 60 deg) detects the ArUco marker next to the handrail
  (OpenCV), the camera slave turns it into the grasp pose in the robot frame r_T_p, the
  pbvs_goal slave into a hand goal in F_g, the Cartesian planner re-plans a quintic to
  every new goal and the task-space controller (Table 1 law, --set ctrl.law=1..4) tracks
  it on DART at 1 kHz. Circular 6878 km reference orbit; differential gravity and
  gravity-gradient torques on every link of both bodies; the ISS drifts and turns slowly
  relative to the robot, and the torso floats, so the marker moves in the robot frame.
  The indirect (kinematic) baseline is humanoid-visual-servoing-indirect.
# Frames: orbit outputs in F_i (ECI); every robot port in F_g (origin on the reference
# point, ECI axes). Geometry (ours, see the book chapter "Scenario 3"): torso frame = F_g at
# t = 0; the marker faces the head camera 0.85 m along its optical axis, turned -0.4 rad
# about the optical axis, which puts the handrail grasp point at (0.387, 0.343, -0.098) m,
# 0.29 m from the left hand's start (q0) and 0.34 rad away in attitude. The ISS pose below
# is g_T_marker (iss_T_marker)^-1 for that marker pose.
slaves:
  orbit:
    fmu: fmi2/SimpleOrbit
    parameters: {a_km: 6878.0, e: 0.0, i_deg: 51.6, raan_deg: 0.0, argp_deg: 0.0,
                 mean_anomaly_deg: 0.0, j2_drift: false}
    step: 0.001
  robot:
    type: dart_multibody
    parameters:
      model: models/humanoid/humanoid.urdf
      # RKMK2: half of RKMK4's forward dynamics; over 10 s within 4.2e-9 m (hand) and
      # 1e-8 rad (joints) of RKMK4 at 0.25 ms, the metrics to 7e-6 relative
      # (benchmarks/bench_visual_servoing.py --integrators; the book's Scenario 3 checks it)
      integrator: rk2
      internal_step: 0.001
      # left arm: start of the reach; right arm: hanging forward
      q0: [1.0249, -1.1706, -0.1399, -1.924, 1.5828, 0.5312, -0.1176,
           0.3, -0.3, 0.0, -0.5, 0.0, 0.0, 0.0]
      target_model: models/iss_handrail/iss_handrail.urdf
      target_base_position0: [2.669105, 0.0, -0.956]
      target_base_quaternion0: [-0.416746077, 0.276265646, 0.721825379, -0.478506135]
      # relative drift of the ISS w.r.t. the robot (m/s, rad/s, F_g)
      target_base_velocity0: [0.0, 0.002, 0.001]
      target_base_omega0: [0.0, 0.0, 0.001]
    start: {base_force: [0, 0, 0], base_torque: [0, 0, 0],
            target_base_force: [0, 0, 0], target_base_torque: [0, 0, 0]}
    step: 0.001
  pert:
    fmu: fmi2/Perturbation
    parameters: {model: models/humanoid/humanoid.urdf, gravity_gradient: true,
                 differential_gravity: exact}
    step: 0.001
  pert_iss:
    fmu: fmi2/Perturbation
    parameters: {model: models/iss_handrail/iss_handrail.urdf, gravity_gradient: true,
                 differential_gravity: exact}
    step: 0.001
  cam:
    type: camera
    parameters: {frame_rate: 30.0, dictionary: DICT_5X5_250, marker_id: 238,
                 marker_length: 0.10, noise_std: 0.0, seed: 0}
    step: 0.001
  goal:
    type: pbvs_goal
    step: 0.001
  planner:
    type: cartesian_planner
    parameters: {duration: 8.0, replan_from: desired}
    step: 0.001
  ctrl:
    type: task_space_controller
    parameters: {model: models/humanoid/humanoid.urdf, frame: left_grasp, law: 3}
    step: 0.001
  monitor:
    type: servo_monitor
    step: 0.01
connections:
  - orbit.position -> pert.position
  - orbit.velocity -> pert.velocity
  - orbit.position -> pert_iss.position
  - orbit.velocity -> pert_iss.velocity
  - robot.link_com_position -> pert.link_com_position[0:45]
  - robot.link_quaternion -> pert.link_quaternion[0:60]
  - robot.link_com_velocity -> pert.link_com_velocity[0:45]
  - pert.link_force[0:45] -> robot.link_force
  - pert.link_torque[0:45] -> robot.link_torque
  - robot.target_link_com_position -> pert_iss.link_com_position[0:3]
  - robot.target_link_quaternion -> pert_iss.link_quaternion[0:4]
  - robot.target_link_com_velocity -> pert_iss.link_com_velocity[0:3]
  - pert_iss.link_force[0:3] -> robot.target_link_force
  - pert_iss.link_torque[0:3] -> robot.target_link_torque
  # camera: poses of the head camera, the marker and the robot base, all -> F_g
  - robot.frame_pose_head_camera -> cam.camera_pose
  - robot.target_frame_pose_marker -> cam.marker_pose
  - goal.base_pose -> cam.robot_pose
  # direct PBVS (Fig. 6): r_T_p -> goal in F_g -> quintic re-plan -> controller
  - cam.grasp_pose_detected -> goal.grasp_pose_detected
  - cam.detected -> goal.detected
  - cam.frame_time -> goal.frame_time
  - robot.base_position -> goal.base_position
  - robot.base_quaternion -> goal.base_quaternion
  - robot.frame_pose_left_grasp -> goal.hand_pose
  - goal.pose_goal -> planner.pose_goal
  - robot.frame_pose_left_grasp -> planner.pose_current
  - robot.base_position -> ctrl.base_position
  - robot.base_quaternion -> ctrl.base_quaternion
  - robot.base_velocity -> ctrl.base_velocity
  - robot.base_omega -> ctrl.base_omega
  - robot.q -> ctrl.q
  - robot.qd -> ctrl.qd
  - planner.pose_desired -> ctrl.pose_desired
  - planner.twist_desired -> ctrl.twist_desired
  - planner.accel_desired -> ctrl.accel_desired
  - pert.link_force[0:45] -> ctrl.link_force
  - pert.link_torque[0:45] -> ctrl.link_torque
  - ctrl.joint_torque -> robot.joint_torque
  # errors against the truth
  - planner.pose_desired -> monitor.pose_desired
  - robot.frame_pose_left_grasp -> monitor.hand_pose
  - robot.target_frame_pose_grasp -> monitor.grasp_true
master:
  algorithm: gauss-seidel
  step: 0.001
  stop_time: 10.0
  extrapolation: 0
record:
  # link poses and the LVLH attitude: what `onorbit-cosim replay` animates
  signals: [robot.link_com_position, robot.link_quaternion, robot.target_link_com_position,
            robot.target_link_quaternion, orbit.q_lvlh, robot.q, robot.base_position,
            robot.base_quaternion, robot.target_base_position,
            robot.target_base_quaternion, robot.frame_pose_left_grasp,
            robot.target_frame_pose_grasp, robot.target_frame_pose_marker, cam.*, goal.*,
            planner.pose_desired, ctrl.joint_torque, ctrl.task_error, monitor.*]
  interval: 0.01
metrics:
  mean_tracking_error_m: {signal: monitor.tracking_error, reduce: mean}
  max_tracking_error_m: {signal: monitor.tracking_error, reduce: max}
  final_grasp_error_m: {signal: monitor.grasp_error, reduce: final}
  final_grasp_error_rad: {signal: monitor.grasp_error_rot, reduce: final}
  detected_final: {signal: cam.detected, reduce: final}
  goal_updates: {signal: goal.goal_updates, reduce: final}
plots:
  - title: Marker position in the robot frame, r_T_m (paper Fig. 15a)
    signals: [cam.marker_pose_detected]
    file: fig15a_marker_pose.png
    ylabel: position [m] / quaternion [-]
  - title: Hand trajectory, desired and measured (paper Fig. 15b)
    signals: [planner.pose_desired, robot.frame_pose_left_grasp]
    file: fig15b_hand_trajectory.png
    ylabel: position [m] / quaternion [-]
  - title: Joint torques (paper Fig. 15c)
    signals: [ctrl.joint_torque]
    file: fig15c_joint_torques.png
    ylabel: torque [N m]
  - title: Tracking error |x_d - x| and grasp error (paper Fig. 15d)
    signals: [monitor.tracking_error, monitor.grasp_error]
    file: fig15d_tracking_error.png
    ylabel: error [m]
