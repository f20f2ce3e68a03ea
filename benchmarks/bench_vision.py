"""Vision pipeline timings at 640x480: ms per render, per detection, and the camera
slave's cost per simulated second (30 Hz frames, stepped at 1 kHz).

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
from onorbit_cosim.vision.slave import CameraSlave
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
    img = cam.render_relative(make_transform(FACING, [0.02, 0.01, 0.6]))[0]
    c = det.detect(img).corners
    m = 0.5 * float(np.max(c.max(0) - c.min(0))) + 16.0
    box = (*(c.min(0) - m), *(c.max(0) + m))
    f_med, f_min = per_call_ms(lambda: det.detect(img), n)
    b_med, b_min = per_call_ms(lambda: det.detect(img, box), n)
    print(f"detect at 0.6 m, whole frame {f_med:.2f} / {f_min:.2f} ms, in the tracking box "
          f"{b_med:.2f} / {b_min:.2f} ms")
    blank = SyntheticCamera(noise_std=2.0).blank()
    b_med, b_min = per_call_ms(lambda: det.detect(blank), n)
    print(f"detect on a frame without marker: {b_med:.2f} / {b_min:.2f} ms")

    # the slave as a scenario runs it: stepped at 1 kHz, a frame every 1/30 s
    s = CameraSlave("cam", noise_std=2.0, blur_sigma=0.5)
    s.setup_experiment(0.0, 2.0)
    s.enter_initialization_mode()
    q = Rotation.from_matrix(FACING).as_quat()
    s.set_start_values({"camera_pose": [0, 0, 0, 0, 0, 0, 1], "robot_pose": [0, 0, 0, 0, 0, 0, 1],
                        "marker_pose": np.concatenate([[0.02, 0.01, 0.6], q])})
    s.exit_initialization_mode()
    h, steps = 0.001, 1000
    for i in range(steps):  # first simulated second: warm-up (noise pool, textures)
        s.do_step(i * h, h)
    frames0, t0 = s.frames_taken, time.perf_counter()
    for i in range(steps, 2 * steps):
        s.do_step(i * h, h)
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    for i in range(2 * steps, 3 * steps):  # cost of the steps without a frame
        s._publish(i * h)
    idle_us = 1e6 * (time.perf_counter() - t0) / steps
    print(f"camera slave, second simulated s at 1 kHz ({s.frames_taken - frames0} frames): "
          f"{1e3 * wall:.1f} ms wall; alone it allows a real-time factor of {1.0 / wall:.0f}x "
          f"(a step without a frame: {idle_us:.1f} us)")

if __name__ == "__main__":
    main()
