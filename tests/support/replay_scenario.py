"""A cheap run with what the 3-D replay and the MCAP export read (tests/test_replay.py,
tests/test_export_mcap.py)."""

from __future__ import annotations

import copy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HUMANOID = ROOT / "models/humanoid/humanoid.urdf"
ISS = ROOT / "models/iss_handrail/iss_handrail.urdf"

# A cheap run with what the replay draws: the humanoid (moving joints and base) and the ISS
# (a second free body with the handrail and marker), an orbit (LVLH), the head camera wired
# to a camera slave (frustum) and a planner (desired hand path).
_SCENARIO = {
    "name": "replay-test",
    "slaves": {
        "orbit": {"type": "simple_orbit", "parameters": {"a_km": 6878.0, "i_deg": 51.6},
                  "step": 0.05},
        "robot": {"type": "dart_multibody", "step": 0.01, "parameters": {
            "model": str(HUMANOID), "target_model": str(ISS), "internal_step": 0.01,
            "qd0": [0.4, -0.3, 0.2, 0.5, -0.2, 0.3, 0.1, 0.2, -0.1, 0.3, 0.2, -0.2, 0.1, 0.0],
            "base_omega0": [0.05, -0.1, 0.08], "base_velocity0": [0.02, 0.0, -0.01],
            "target_base_position0": [2.669105, 0.0, -0.956],
            "target_base_quaternion0": [-0.416746077, 0.276265646, 0.721825379, -0.478506135],
            "target_base_omega0": [0.0, 0.0, 0.2]},
            "start": {"base_force": [0] * 3, "base_torque": [0] * 3, "link_force": [0] * 45,
                      "link_torque": [0] * 45, "joint_torque": [0] * 14,
                      "target_base_force": [0] * 3, "target_base_torque": [0] * 3,
                      "target_link_force": [0] * 3, "target_link_torque": [0] * 3}},
        "cam": {"type": "camera", "step": 0.01,
                "parameters": {"width": 64, "height": 48, "supersampling": 1,
                               "frame_rate": 10.0, "hfov_deg": 50.0},
                "start": {"robot_pose": [0, 0, 0, 0, 0, 0, 1]}},
        "planner": {"type": "cartesian_planner", "step": 0.01,
                    "parameters": {"duration": 0.5},
                    "start": {"pose_goal": [0.4, 0.35, -0.1, 0.0, 0.0, 0.0, 1.0]}},
    },
    "connections": [
        "robot.frame_pose_head_camera -> cam.camera_pose",
        "robot.target_frame_pose_marker -> cam.marker_pose",
        "robot.frame_pose_left_grasp -> planner.pose_current",
    ],
    "master": {"step": 0.01, "stop_time": 0.5},
    "record": {"signals": ["robot.link_com_position", "robot.link_quaternion",
                           "robot.target_link_com_position", "robot.target_link_quaternion",
                           "robot.base_position", "robot.base_quaternion", "robot.q",
                           "orbit.q_lvlh", "planner.pose_desired",
                           "robot.frame_pose_left_grasp"], "interval": 0.01},
}



def scenario(**camera_params) -> dict:
    """A fresh copy of the scenario; ``camera_params`` go to the camera slave."""
    s = copy.deepcopy(_SCENARIO)
    s["slaves"]["cam"]["parameters"].update(camera_params)
    return s


SCENARIO = scenario()
