"""Figures: element names, one unit per axis (a pose in two panels), ylabel, titles.

Truth: the URDF's joint names read with ElementTree (not our parser), the pose layout
``[x, y, z, qx, qy, qz, qw]`` and its units (architecture.md: metres, then a unit
quaternion).
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

import onorbit_cosim
from onorbit_cosim.cli import main as cli_main
from onorbit_cosim.plotting import figure, plot_result
from onorbit_cosim.result_meta import element_names, load_run_scenario
from onorbit_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
HUMANOID = ROOT / "models/humanoid/humanoid.urdf"

SCENARIO = {
    "name": "plot-test",
    "slaves": {
        "robot": {"type": "dart_multibody", "step": 0.01, "parameters": {
            "model": str(HUMANOID), "internal_step": 0.01, "qd0": [0.1] * 14},
            "start": {"base_force": [0] * 3, "base_torque": [0] * 3, "link_force": [0] * 45,
                      "link_torque": [0] * 45, "joint_torque": [0] * 14}},
        "planner": {"type": "cartesian_planner", "step": 0.01, "parameters": {"duration": 0.2},
                    "start": {"pose_goal": [0.4, 0.35, -0.1, 0.0, 0.0, 0.0, 1.0]}},
    },
    "connections": ["robot.frame_pose_left_grasp -> planner.pose_current"],
    "master": {"step": 0.01, "stop_time": 0.2},
    "record": {"signals": ["robot.q", "robot.frame_pose_left_grasp", "planner.pose_desired",
                           "planner.twist_desired", "robot.link_com_position"]},
    "plots": [
        {"title": "Hand pose, desired and measured",
         "signals": ["planner.pose_desired", "robot.frame_pose_left_grasp", "planner.nope"],
         "file": "hand.png", "ylabel": "position [m] / quaternion [-]"},
        {"title": "Joints", "signals": ["robot.q"], "file": "q.png", "ylabel": "angle [rad]"},
    ],
}


def urdf_joint_names(path: Path) -> list[str]:
    """Moving joints in file order (the humanoid's file order is its depth-first order)."""
    return [j.get("name") for j in ET.parse(path).getroot().findall("joint")
            if j.get("type") in ("revolute", "continuous", "prismatic")]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    # a run refuses a plot of an unrecorded signal (issue 12): run without 'planner.nope'
    ran = copy.deepcopy(SCENARIO)
    ran["plots"][0]["signals"].remove("planner.nope")
    return onorbit_cosim.run(ran, out=tmp_path_factory.mktemp("plots") / "run")


def test_pose_two_panels_with_units(result):
    scen = load_run_scenario(result.folder)
    fig, panels = figure(result, ["planner.pose_desired"], "t", None, scen)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 2
    assert axes[0].get_ylabel() == "position [m]"
    assert axes[1].get_ylabel() == "quaternion [1]"
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == ["x", "y", "z"]
    assert [t.get_text() for t in axes[1].get_legend().get_texts()] == ["qx", "qy", "qz", "qw"]
    assert len(axes[0].lines) == 3 and len(axes[1].lines) == 4
    # a twist: two units, two panels
    fig, _ = figure(result, ["planner.twist_desired"], "t", None, scen)
    assert [ax.get_ylabel() for ax in fig.axes] == ["twist_desired [m/s]",
                                                    "twist_desired [rad/s]"]


def test_joint_names_every_element_and_ylabel(result):
    scen = load_run_scenario(result.folder)
    names = urdf_joint_names(HUMANOID)
    assert len(names) == 14
    assert element_names(result, "robot.q", scen) == names
    fig, _ = figure(result, ["robot.q"], "Joints", "angle [rad]", scen)
    (ax,) = fig.axes
    assert len(ax.lines) == 14  # every element drawn (the old plots cut at 12)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == names
    assert ax.get_ylabel() == "angle [rad]"
    assert fig._suptitle.get_text() == "Joints"
    # 45 per-link elements: all drawn, the legend says what it leaves out
    fig, _ = figure(result, ["robot.link_com_position"], "", None, scen)
    (ax,) = fig.axes
    assert len(ax.lines) == 45
    assert "first 20 of 45" in ax.get_legend().get_title().get_text()
    assert ax.get_legend().get_texts()[0].get_text() == "torso.x"


def test_scenario_plots_and_messages(result, capsys):
    # plots of a scenario that names a signal this result lacks (another scenario's plot
    # list, or a results folder from before the check): left out with a note
    scen = load_scenario(SCENARIO)
    notes: list[str] = []
    files = plot_result(result, scen, notes)
    assert sorted(f.name for f in files) == ["hand.png", "q.png"]
    assert notes == ["hand.png: not recorded, left out: planner.nope"]
    fig, panels = figure(result, ["planner.pose_desired", "robot.frame_pose_left_grasp"],
                         "x", "position [m] / quaternion [-]", scen)
    assert [ax.get_ylabel() for ax in fig.axes] == ["position [m]", "quaternion [-]"]
    assert len(fig.axes[0].lines) == 6 and len(fig.axes[1].lines) == 8  # both overlaid
    # the same through `plot` on a folder whose scenario.yaml has that plot list
    (result.folder / "scenario.yaml").write_text(yaml.safe_dump(SCENARIO, sort_keys=False))
    assert cli_main(["plot", str(result.folder)]) == 0
    assert "note: hand.png: not recorded" in capsys.readouterr().out
