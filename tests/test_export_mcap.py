"""``onorbit-cosim export RESULTS --mcap``: the run as MCAP with ROS 2 messages, read back
with the ``mcap`` reader and the ``mcap-ros2-support`` decoder (an independent CDR
decoder of the message definitions we write).

Truth: the recorded signals (``Result``), the model's joint names read from the URDF with
ElementTree, the saved camera PNGs read with Pillow.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter

import numpy as np
import pytest
from replay_scenario import HUMANOID, scenario

import onorbit_cosim
from onorbit_cosim.cli import main as cli_main


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mcap")
    result = onorbit_cosim.run(scenario(save_dir=str(tmp / "frames"), save_every=2),
                               out=tmp / "run")
    out = tmp / "run.mcap"
    assert cli_main(["export", str(result.folder), "--mcap", str(out)]) == 0
    return result, out, tmp


def read_all(path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        msgs = [(ch.topic, sc.name, m.log_time, dec)
                for sc, ch, m, dec in reader.iter_decoded_messages()]
    return summary, msgs


def test_topics_schemas_counts(exported):
    result, out, tmp = exported
    summary, msgs = read_all(out)
    n = len(result.time("robot.q"))
    counts = Counter(t for t, _, _, _ in msgs)
    frames = sorted((tmp / "frames").glob("cam_*.png"))
    assert len(frames) == 3  # 0.5 s at 10 frames/s: frames 0..4 taken, every 2nd saved
    assert counts == {"/robot/joint_states": n, "/tf": n, "/planner/pose_desired": n,
                      "/robot/frame_pose_left_grasp": n, "/cam/image": len(frames)}
    types = {t: s for t, s, _, _ in msgs}
    assert types == {"/robot/joint_states": "sensor_msgs/msg/JointState",
                     "/tf": "tf2_msgs/msg/TFMessage",
                     "/planner/pose_desired": "geometry_msgs/msg/PoseStamped",
                     "/robot/frame_pose_left_grasp": "geometry_msgs/msg/PoseStamped",
                     "/cam/image": "sensor_msgs/msg/Image"}
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert summary.statistics.message_count == len(msgs)


def test_joint_state_pose_tf_and_image_equal_the_record(exported):
    from PIL import Image

    result, out, tmp = exported
    _, msgs = read_all(out)
    t, q = result.signal("robot.q")
    k = 23
    js = [d for top, _, _, d in msgs if top == "/robot/joint_states"]
    assert js[k].header.stamp.sec * 10**9 + js[k].header.stamp.nanosec == round(t[k] * 1e9)
    assert list(js[k].name) == [j.get("name") for j in ET.parse(HUMANOID).getroot()
                                .findall("joint") if j.get("type") == "revolute"]
    np.testing.assert_array_equal(js[k].position, q[k])  # float64 both ways: exact
    pd = [d for top, _, _, d in msgs if top == "/planner/pose_desired"][k]
    x = result.values("planner.pose_desired")[k]
    assert [pd.pose.position.x, pd.pose.position.y, pd.pose.position.z,
            pd.pose.orientation.x, pd.pose.orientation.y, pd.pose.orientation.z,
            pd.pose.orientation.w] == x.tolist()
    tf = [d for top, _, _, d in msgs if top == "/tf"][k]
    by_child = {tr.child_frame_id: tr for tr in tf.transforms}
    # the named frame left_grasp equals the recorded frame pose (DART's)
    fp = result.values("robot.frame_pose_left_grasp")[k]
    tr = by_child["humanoid/left_grasp"]
    assert tr.header.frame_id == "world"
    np.testing.assert_allclose([tr.transform.translation.x, tr.transform.translation.y,
                                tr.transform.translation.z], fp[:3], atol=1e-12)
    q_fp = [tr.transform.rotation.x, tr.transform.rotation.y, tr.transform.rotation.z,
            tr.transform.rotation.w]
    assert min(np.abs(q_fp - fp[3:]).max(), np.abs(q_fp + fp[3:]).max()) < 1e-12
    qtor = result.values("robot.link_quaternion")[k][:4]
    rot = by_child["humanoid/torso"].transform.rotation
    np.testing.assert_allclose([rot.x, rot.y, rot.z, rot.w], qtor, atol=0)
    assert "iss_handrail/marker" in by_child and "lvlh" in {
        tr.child_frame_id for d in [m for top, _, _, m in msgs if top == "/tf"]
        for tr in d.transforms}
    img = [d for top, _, _, d in msgs if top == "/cam/image"][1]
    png = np.asarray(Image.open(sorted((tmp / "frames").glob("cam_*.png"))[1]).convert("RGB"))
    arr = np.frombuffer(bytes(img.data), np.uint8).reshape(img.height, img.width, 3)
    assert img.encoding == "bgr8"
    np.testing.assert_array_equal(arr[:, :, ::-1], png)
    # frame 2 (the second saved) is taken at 0.2 s, the first 0.01 s step at or after 2/10 s
    assert img.header.stamp.sec == 0 and img.header.stamp.nanosec == 200_000_000


def test_export_bad_input(tmp_path, capsys):
    assert cli_main(["export", str(tmp_path), "--mcap", str(tmp_path / "x.mcap")]) == 2
    assert "not a results folder" in capsys.readouterr().err
