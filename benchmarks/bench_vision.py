"""Vision pipeline timings at 640x480: ms per render and per detection (whole frame and
the camera slave's tracking window), and the vision slaves' CPU time per 1 ms step as the
visual-servoing scenario runs them (camera: 30 Hz frames, stepped at 1 kHz; goal at 1 kHz;
monitor at 100 Hz).

Run: ``.venv/bin/python benchmarks/bench_vision.py [--repeat N]``. Prints figures only (no
asserts; timing varies with the machine's load).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.spatial.transform import Rotation

from onorbit_cosim.vision.aruco import MarkerDetector
from onorbit_cosim.vision.camera import SyntheticCamera
from onorbit_cosim.vision.slave import CameraSlave, GraspGoal, ServoMonitor, tracking_window
from onorbit_cosim.vision.transforms import make_transform

FACING = Rotation.from_euler("x", 170, degrees=True).as_matrix()


def per_call_ms(fn, repeat: int) -> tuple[float, float]:
    """(median, min) wall time of ``fn()`` in ms."""
    fn()  # warm-up (texture cache, noise pool)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times), min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=100)
    n = ap.parse_args().repeat
    det = MarkerDetector()
    print("render and detect, 640x480, marker side 0.10 m (median / min ms)")
    print(f"{'distance m':>10} {'noise':>6} {'blur':>5} {'ss':>3} {'render ms':>16} "
          f"{'detect ms':>16}")
    for d in (0.3, 0.6, 1.0, 2.0):
        T = make_transform(FACING, [0.02, 0.01, d])
        for noise, blur, ss in ((0.0, 0.0, 3), (2.0, 0.5, 3), (2.0, 0.5, 1)):
            cam = SyntheticCamera(noise_std=noise, blur_sigma=blur, supersampling=ss, seed=0)
            r_med, r_min = per_call_ms(lambda cam=cam, T=T: cam.render_relative(T), n)
            img = cam.render_relative(T)[0]
            d_med, d_min = per_call_ms(lambda img=img: det.detect(img), n)
            print(f"{d:10.1f} {noise:6.1f} {blur:5.1f} {ss:3d} {r_med:8.2f} / {r_min:5.2f} "
                  f"{d_med:8.2f} / {d_min:5.2f}")
    cam = SyntheticCamera(noise_std=2.0, blur_sigma=0.5)
    T = make_transform(FACING, [0.02, 0.01, 0.6])
    img, info = cam.render_relative(T)
    box = tracking_window(det.detect(img).corners, cam.intrinsics)
    f_med, f_min = per_call_ms(lambda: cam.render_relative(T), n)
    w_med, w_min = per_call_ms(lambda: cam.render_relative(T, window=box, noise=info.noise), n)
    print(f"render at 0.6 m, whole frame {f_med:.2f} / {f_min:.2f} ms, the tracking window "
          f"{box} only {w_med:.2f} / {w_min:.2f} ms")
    crop, winfo = cam.render_relative(T, window=box, noise=info.noise)
    f_med, f_min = per_call_ms(lambda: det.detect(img), n)
    b_med, b_min = per_call_ms(lambda: det.detect(crop, origin=winfo.origin), n)
    print(f"detect at 0.6 m, whole frame {f_med:.2f} / {f_min:.2f} ms, in the tracking window "
          f"{b_med:.2f} / {b_min:.2f} ms")
    blank = SyntheticCamera(noise_std=2.0).blank()
    b_med, b_min = per_call_ms(lambda: det.detect(blank), n)
    print(f"detect on a frame without marker: {b_med:.2f} / {b_min:.2f} ms")
    slaves()


def _started(slave, inputs):
    slave.setup_experiment(0.0, 10.0)
    slave.enter_initialization_mode()
    slave.set_start_values(inputs)
    slave.exit_initialization_mode()
    return slave


def slaves(seconds: float = 2.0) -> None:
    """The vision slaves as humanoid-visual-servoing runs them: camera (its marker, 0.85 m
    away, drifting across the view) and goal stepped at 1 kHz, a frame every 1/30 s, the
    monitor at 100 Hz. CPU time per 1 ms step; the camera's OpenCV work per simulated s."""
    clock = time.process_time
    q = (Rotation.from_rotvec([0, 0, -0.4]) * Rotation.from_matrix(FACING)).as_quat()
    cam = _started(CameraSlave("cam", dictionary="DICT_5X5_250", marker_id=238),
                   {"camera_pose": [0, 0, 0, 0, 0, 0, 1], "robot_pose": [0, 0, 0, 0, 0, 0, 1],
                    "marker_pose": np.r_[0.02, 0.01, 0.85, q]})
    lib = {"render": 0.0, "detect": 0.0}
    for key, obj, name in (("render", cam._camera, "render_relative"),
                           ("detect", cam._detector, "detect")):
        fn = getattr(obj, name)

        def timed(*a, _fn=fn, _key=key, **k):
            c0 = clock()
            try:
                return _fn(*a, **k)
            finally:
                lib[_key] += clock() - c0
        setattr(obj, name, timed)
    goal = _started(GraspGoal("goal"), {"hand_pose": [0.3, 0.3, 0, 0, 0, 0, 1]})
    mon = _started(ServoMonitor("monitor"), {
        "pose_desired": [0.3, 0.3, 0, 0, 0.1, 0, 0.99], "hand_pose": [0.31, 0.3, 0, 0, 0, 0, 1],
        "grasp_true": [0.4, 0.3, -0.1, 0.1, 0, 0, 0.99]})
    h, steps = 0.001, int(round(seconds / 0.001))
    spent = {"cam": 0.0, "cam idle": 0.0, "goal": 0.0, "goal new frame": 0.0, "goal out": 0.0,
             "monitor": 0.0}
    idle = new_frames = 0
    goal_frame = goal.y["goal_frame_time"][0]
    for i in range(steps):
        t = i * h
        cam.u["marker_pose"][0] = 0.02 + 2e-5 * i
        for k in ("grasp_pose_detected", "detected", "frame_time"):
            goal.u[k][:] = cam.y[k]
        frames = cam.frames_taken
        c0 = clock()
        cam.do_step(t, h)
        c1 = clock()
        goal.do_step(t, h)
        c2 = clock()
        goal.update_outputs(t + h)
        c3 = clock()
        spent["cam"] += c1 - c0
        if cam.frames_taken == frames:
            spent["cam idle"] += c1 - c0
            idle += 1
        spent["goal"] += c2 - c1
        if goal.y["goal_frame_time"][0] != goal_frame:
            goal_frame = goal.y["goal_frame_time"][0]
            spent["goal new frame"] += c2 - c1
            new_frames += 1
        spent["goal out"] += c3 - c2
        if i % 10 == 0:
            c0 = clock()
            mon.do_step(t, 0.01)
            spent["monitor"] += clock() - c0
    c0 = clock()
    for _ in range(steps):  # the timer's own cost, taken off every figure
        clock()
    tick = (clock() - c0) / steps
    us = {k: 1e6 * (v / steps - tick) for k, v in spent.items()}
    us["cam idle"] = 1e6 * (spent["cam idle"] / max(idle, 1) - tick)
    us["monitor"] = 1e6 * (spent["monitor"] / (steps / 10) - tick)
    us["goal new frame"] = 1e6 * (spent["goal new frame"] / max(new_frames, 1) - tick)
    print(f"vision slaves as in humanoid-visual-servoing, {seconds:g} s at 1 kHz "
          f"({cam.frames_taken} frames, timer cost {1e6 * tick:.1f} us removed): camera "
          f"{us['cam']:.1f} us per step ({us['cam idle']:.2f} us for a step without a frame); "
          f"per simulated s, rendering {1e3 * lib['render'] / seconds:.1f} ms and detection + "
          f"pose {1e3 * lib['detect'] / seconds:.1f} ms of CPU")
    print(f"goal do_step {us['goal']:.2f} us + update_outputs {us['goal out']:.2f} us per step "
          f"(a new goal from a frame: {us['goal new frame']:.0f} us, {new_frames} times); "
          f"monitor {us['monitor']:.1f} us per call at 10 ms ({us['monitor'] / 10:.2f} us per "
          f"1 ms step)")


if __name__ == "__main__":
    main()
