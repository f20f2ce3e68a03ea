"""Custom Path: through every waypoint with the given velocities, continuous acceleration,
attitude interpolation, input formats, bad waypoints."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.orbit.constants import MU_EARTH
from onorbit_cosim.orbit.custom_path import CustomPath, WaypointError
from onorbit_cosim.orbit.elements import kepler_propagate
from onorbit_cosim.orbit.slave import CustomPathSlave

T = np.array([0.0, 7.0, 10.0, 25.0, 31.0, 50.0])
P = np.array([[0, 0, 0], [1, 2, 0], [3, 1, 1], [2, -2, 4], [0, 0, 3], [1, 1, 1]], float)
V = np.array([[0, 0, 0], [0.3, 0.1, 0], [0.1, -0.2, 0.2], [-0.2, 0, 0.1], [0, 0.2, -0.1],
              [0, 0, 0]], float)
A = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.02, 0], [0, 0, -0.01], [0.01, 0.01, 0],
              [0, 0, 0]], float)


def _jumps(path: CustomPath, k: int, eps=1e-7):
    """Left/right limits of derivative k at the interior waypoints."""
    out = []
    for t in T[1:-1]:
        left = path._poly(t - eps, nu=k) if k else path._poly(t - eps)
        right = path._poly(t + eps, nu=k) if k else path._poly(t + eps)
        out.append(np.abs(left - right).max())
    return max(out)


@pytest.mark.parametrize("given", ["p", "pv", "pva"])
def test_passes_waypoints_with_velocities_and_c2(given):
    rows = np.column_stack([T, P] + ([V] if "v" in given else []) + ([A] if "a" in given else []))
    path = CustomPath(rows)
    for k, t in enumerate(T):
        r, v, a, _ = path.state(t)
        assert np.allclose(r, P[k], atol=1e-12)
        if "v" in given:
            assert np.allclose(v, V[k], atol=1e-12)
        if "a" in given:
            assert np.allclose(a, A[k], atol=1e-12)
    # position, velocity and acceleration continuous at every interior waypoint
    for k in (0, 1, 2):
        assert _jumps(path, k) < 1e-6
    # ... and that the check can see a jump: jerk generally is discontinuous (quintic C2)
    if given == "pv":
        assert _jumps(path, 3) > 1e-4


def test_orbit_sampled_path_reproduces_the_orbit():
    """Waypoints (position + velocity) every 60 s from an f-and-g propagated orbit; the
    interpolated path between waypoints stays within 2 mm of the orbit (the waypoint
    accelerations are estimated to fourth order: errors ~ (n h)^4 r / 1000 ~ 1 mm)."""
    r0, v0 = np.array([7000e3, 0.0, 0.0]), np.array([0.0, 6000.0, 4000.0])
    ts = np.arange(0.0, 1801.0, 60.0)
    rows = [np.r_[t, *kepler_propagate(r0, v0, t)] for t in ts]
    path = CustomPath(np.array(rows))
    for t in np.arange(30.0, 1770.0, 97.0):
        r_true, v_true = kepler_propagate(r0, v0, t)
        r, v, a, _ = path.state(t)
        assert np.linalg.norm(r - r_true) < 2e-3
        assert np.linalg.norm(v - v_true) < 1e-4
        assert np.linalg.norm(a + MU_EARTH * r_true / np.linalg.norm(r_true) ** 3) < 3e-5


def test_attitude_interpolation_through_waypoints():
    q = Rotation.from_euler("xyz", [[0, 0, 0], [20, 10, 5], [40, -10, 30], [10, 30, 90],
                                    [0, 45, 120], [0, 0, 180]], degrees=True)
    rows = np.column_stack([T, P, V, q.as_quat()])
    s = CustomPathSlave("p", waypoints=rows)
    s.setup_experiment(0.0, 50.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    ys = {}
    for t in np.arange(0.0, 50.0, 0.5):
        s.do_step(t, 0.5)
        ys[t + 0.5] = {n: v.copy() for n, v in s.y.items()}
    for k, t in enumerate(T[1:], start=1):
        got = Rotation.from_quat(ys[t]["q_lvlh"])
        assert (got * q[k].inv()).magnitude() < 1e-10
    # omega (F_i axes) is the rate of the interpolated attitude: central differences
    path = s.path
    t, d = 17.0, 1e-4
    Rm, Rc, Rp = (path.attitude(x)[0] for x in (t - d, t, t + d))
    W = (Rp - Rm) / (2 * d) @ Rc.T
    _, w, wd = path.attitude(t)
    assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], w, atol=1e-7)
    assert np.allclose((path.attitude(t + d)[1] - path.attitude(t - d)[1]) / (2 * d), wd,
                       atol=1e-6)


def test_file_and_inline_formats_agree(tmp_path):
    csv_file = tmp_path / "wp.csv"
    lines = ["t,x,y,z,vx,vy,vz"] + [",".join(map(str, [t, *p, *v])) for t, p, v in zip(T, P, V,
                                                                                        strict=True)]
    csv_file.write_text("\n".join(lines))
    items = [{"t": float(t), "position": p.tolist(), "velocity": v.tolist()}
             for t, p, v in zip(T, P, V, strict=True)]
    yaml_file = tmp_path / "wp.yaml"
    import yaml

    yaml_file.write_text(yaml.safe_dump({"waypoints": items}))
    sources = [str(csv_file), str(yaml_file), json.dumps(items), items,
               np.column_stack([T, P, V])]
    ref = CustomPath(sources[-1]).state(12.3)[0]
    for src in sources:
        assert np.allclose(CustomPath(src).state(12.3)[0], ref, atol=1e-12)


@pytest.mark.parametrize(
    ("waypoints", "match"),
    [
        ([[0, 1, 2, 3], [1, 1, 2, 3], [1, 2, 2, 3]], "strictly increasing"),
        ([[0, 1, 2, 3], [2, 1, 2, 3], [1, 2, 2, 3]], r"t\[1\] = 2 s, t\[2\] = 1 s"),
        ([[0, 1, 2, 3]], "at least 2 waypoints"),
        ([[0, 1, 2], [1, 2, 3]], "3 columns"),
        ([{"t": 0, "position": [1, 2, 3]}, {"t": 1, "position": [1, 2]}], "3 numbers"),
        ([{"t": 0, "position": [1, 2, 3], "velocity": [0, 0, 0]},
          {"t": 1, "position": [1, 2, 4]}], "at some waypoints but not"),
        ("/no/such/file.csv", "does not exist"),
        ("", "required"),
    ],
)
def test_bad_waypoints_fail_at_initialization(waypoints, match):
    s = CustomPathSlave("path", waypoints=waypoints)
    s.enter_initialization_mode()
    with pytest.raises(SlaveError, match=match) as info:
        s.exit_initialization_mode()
    assert "parameter 'waypoints'" in str(info.value)


def test_leaving_the_waypoint_times_is_an_error():
    s = CustomPathSlave("path", waypoints=np.column_stack([T, P + [7e6, 1e5, 0.0]]))
    s.setup_experiment(0.0, 60.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    with pytest.raises(SlaveError, match=r"outside the waypoint times \[0, 50\] s"):
        s.do_step(45.0, 10.0)


def test_degenerate_lvlh_is_reported():
    # radial straight line: position parallel to velocity, LVLH undefined
    rows = [[0, 7e6, 0, 0], [10, 7.1e6, 0, 0], [20, 7.2e6, 0, 0]]
    s = CustomPathSlave("path", waypoints=rows)
    s.enter_initialization_mode()
    with pytest.raises(SlaveError, match="LVLH frame undefined"):
        s.exit_initialization_mode()


def test_custom_path_rejects_a_bad_waypoint_file_type(tmp_path):
    f = tmp_path / "wp.txt"
    f.write_text("0 1 2 3")
    with pytest.raises(WaypointError, match="expected a .csv"):
        CustomPath(str(f))
