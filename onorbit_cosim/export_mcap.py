"""A results folder as MCAP with ROS 2 messages (``onorbit-cosim export RESULTS --mcap``),
for Foxglove or ``ros2 bag convert``; written with the ``mcap`` and ``mcap-ros2-support``
packages (CDR encoding, the message definitions as ``ros2msg`` text schemas).

Topics (log and header time: simulation time since t = 0, in ns; frames: ``world`` = F_g):

==================================  ==========================  ===========================
topic                               type                        from
==================================  ==========================  ===========================
``/<slave>/joint_states``           sensor_msgs/msg/JointState  ``<slave>.q`` (+ ``qd`` as
                                                                velocity when recorded at the
                                                                same times), joint names from
                                                                the model; ``/<slave>/target/
                                                                joint_states`` for ``target_q``
``/tf``                             tf2_msgs/msg/TFMessage      every link of every
                                                                ``dart_multibody`` body
                                                                (``<model>/<link>``), its
                                                                named frames
                                                                (``<model>/<frame>``) and
                                                                ``lvlh`` (from ``q_lvlh``),
                                                                all as children of ``world``
``/<slave>/<port>``                 geometry_msgs/msg/          every recorded 7-element pose
                                    PoseStamped                 port (goals, desired and
                                                                measured poses); frame_id
                                                                ``world`` for F_g, else the
                                                                port's frame
``/<camera>/image``                 sensor_msgs/msg/Image       PNG frames a ``camera`` slave
                                                                saved (``save_dir``,
                                                                ``save_every``), ``bgr8``
==================================  ==========================  ===========================

Link poses come from the same place as the 3-D replay's (:mod:`onorbit_cosim.replay`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from onorbit_cosim.result_meta import load_run_scenario, model_of, port_metadata, signal_size

_SEP = "=" * 80

_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\n"
                               "geometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\n"
                                      "geometry_msgs/Transform transform\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "sensor_msgs/JointState": "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
                              "float64[] velocity\nfloat64[] effort\n",
    "sensor_msgs/Image": "std_msgs/Header header\nuint32 height\nuint32 width\n"
                         "string encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
}


class ExportError(Exception):
    """A results folder that cannot be exported; the message says why."""


def msgdef(name: str) -> str:
    """The ROS 2 message definition of ``pkg/Name`` with its dependencies appended
    (the ``ros2msg`` schema encoding)."""
    out, seen, todo = [_DEFS[name]], {name}, [name]
    while todo:
        for line in _DEFS[todo.pop(0)].splitlines():
            typ = line.split()[0].rstrip("[]")
            if "/" in typ and typ not in seen:
                seen.add(typ)
                todo.append(typ)
                out.append(f"{_SEP}\nMSG: {typ}\n{_DEFS[typ]}")
    return "\n".join(out)


def _stamp(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _ns(t: float) -> int:
    return max(0, int(round(t * 1e9)))


def export_mcap(folder, out) -> dict[str, int]:
    """Write ``out`` (.mcap) from a results folder; returns messages per topic."""
    from mcap_ros2.writer import Writer

    from onorbit_cosim.cosim.results import Result
    from onorbit_cosim.replay import _body_tracks

    result = Result.open(folder)
    scen = load_run_scenario(folder)
    if scen is None:
        raise ExportError(f"{folder}: no scenario.yaml (needed for the models and frames)")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    counts: dict[str, int] = {}
    events: list[tuple[int, str, str, dict]] = []  # (ns, topic, type, message)

    def add(t, topic, typ, msg):
        events.append((_ns(t), topic, typ, msg))
        counts[topic] = counts.get(topic, 0) + 1

    recorded = set(result.signals)
    tf_rows: dict[int, list] = {}
    for sname, spec in scen.spec.slaves.items():
        if spec.type != "dart_multibody":
            continue
        for pre in ("", "target_"):
            tree = model_of(scen, sname, pre + "q")
            if tree is None or (pre and not (spec.parameters or {}).get("target_model")):
                continue
            qn = f"{sname}.{pre}q"
            if qn in recorded and tree.n_dof:
                t, q = result.signal(qn)
                q = np.asarray(q, float).reshape(len(t), -1)
                qd = None
                if f"{sname}.{pre}qd" in recorded:
                    tv, v = result.signal(f"{sname}.{pre}qd")
                    if len(tv) == len(t) and np.array_equal(tv, t):
                        qd = np.asarray(v, float).reshape(len(t), -1)
                topic = f"/{sname}/{'target/' if pre else ''}joint_states"
                for i, ti in enumerate(t):
                    add(ti, topic, "sensor_msgs/JointState", {
                        "header": {"stamp": _stamp(ti), "frame_id": ""},
                        "name": list(tree.joint_names), "position": q[i].tolist(),
                        "velocity": qd[i].tolist() if qd is not None else [], "effort": []})
            tracks = _body_tracks(result, sname, pre, tree)
            if tracks is None:
                continue
            t, pos, quat, _ = tracks
            from onorbit_cosim.rotations import quat_from_matrix, quats_to_matrices

            R = quats_to_matrices(quat.reshape(-1, 4)).reshape(len(t), tree.n_links, 3, 3)
            for i, ti in enumerate(t):
                row = tf_rows.setdefault(_ns(ti), [])
                for k, lk in enumerate(tree.links):
                    row.append((f"{tree.name}/{lk.name}", pos[i, k], quat[i, k]))
                for fname, fr in sorted(tree.frames.items()):
                    Rk, pk = R[i, fr.link], pos[i, fr.link]
                    row.append((f"{tree.name}/{fname}", pk + Rk @ fr.transform[:3, 3],
                                np.array(quat_from_matrix(Rk @ fr.transform[:3, :3]))))
    for name in sorted(recorded):
        if name.endswith(".q_lvlh") and signal_size(result, name) == 4:
            t, ql = result.signal(name)
            for i, ti in enumerate(t):
                tf_rows.setdefault(_ns(ti), []).append(("lvlh", np.zeros(3), ql[i]))
    for ns, row in sorted(tf_rows.items()):
        ti = ns * 1e-9
        add(ti, "/tf", "tf2_msgs/TFMessage", {"transforms": [{
            "header": {"stamp": _stamp(ti), "frame_id": "world"}, "child_frame_id": child,
            "transform": {"translation": dict(zip("xyz", map(float, p), strict=True)),
                          "rotation": dict(zip("xyzw", map(float, q), strict=True))}}
            for child, p, q in row]})

    for name in sorted(recorded):
        md = port_metadata(result, name)
        if signal_size(result, name) != 7 or md["unit"].replace(" ", "") != "m,1":
            continue
        t, x = result.signal(name)
        frame = "world" if md["frame"] in ("F_g", "") else md["frame"]
        topic = "/" + name.replace(".", "/")
        for i, ti in enumerate(t):
            add(ti, topic, "geometry_msgs/PoseStamped", {
                "header": {"stamp": _stamp(ti), "frame_id": frame},
                "pose": {"position": dict(zip("xyz", map(float, x[i, :3]), strict=True)),
                         "orientation": dict(zip("xyzw", map(float, x[i, 3:]), strict=True))}})

    for cname, spec in scen.spec.slaves.items():
        p = spec.parameters or {}
        if spec.type != "camera" or not p.get("save_dir") or not p.get("save_every"):
            continue
        frames = _saved_frames(Path(folder), Path(p["save_dir"]), cname)
        rate = float(p.get("frame_rate", 30.0))
        step = spec.step or scen.spec.master.step
        t0 = scen.spec.master.start_time
        for k, f in frames:
            import cv2

            img = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if img is None:
                continue
            # frame k is taken at the first camera step at or after t0 + k / frame_rate
            tk = t0 + math.ceil((k / rate) / step - 1e-9) * step
            add(tk - t0, f"/{cname}/image", "sensor_msgs/Image", {
                "header": {"stamp": _stamp(tk - t0), "frame_id": f"{cname}_optical"},
                "height": img.shape[0], "width": img.shape[1], "encoding": "bgr8",
                "is_bigendian": 0, "step": img.shape[1] * 3, "data": img.tobytes()})

    if not events:
        raise ExportError(f"{folder}: nothing to export (no joint states, link poses, pose "
                          "ports or camera frames recorded)")
    events.sort(key=lambda e: e[0])
    with open(out, "wb") as f:
        w = Writer(f)
        schemas = {}
        for typ in sorted({e[2] for e in events}):
            pkg, nm = typ.split("/")
            schemas[typ] = w.register_msgdef(f"{pkg}/msg/{nm}", msgdef(typ))
        seq: dict[str, int] = {}
        for ns, topic, typ, msg in events:
            seq[topic] = seq.get(topic, -1) + 1
            w.write_message(topic=topic, schema=schemas[typ], message=msg, log_time=ns,
                            publish_time=ns, sequence=seq[topic])
        w.add_metadata("onorbit-cosim", {"scenario": scen.name,
                                         "time": "simulation time since t = 0",
                                         "world": "F_g (origin on the reference orbit, "
                                                  "ECI axes)"})
        w.finish()
    return counts


def _saved_frames(folder: Path, save_dir: Path, cname: str) -> list[tuple[int, Path]]:
    for d in ([save_dir] if save_dir.is_absolute() else [Path.cwd() / save_dir,
                                                           folder / save_dir]):
        files = sorted(d.glob(f"{cname}_*.png")) if d.is_dir() else []
        if files:
            out = []
            for f in files:
                try:
                    out.append((int(f.stem.rsplit("_", 1)[1]), f))
                except ValueError:
                    continue
            return out
    return []
