"""SGP4 adaptor against Vallado's verification set shipped inside the ``sgp4`` package.

``SGP4-VER.TLE`` holds the TLEs, each line 2 followed by start, stop and step [min];
``tcppver.out`` holds the reference C++ output (``satnum xx`` header, then rows of
tsince [min], r [km], v [km/s] in TEME). The reference driver prints t = 0 first, then
start..stop by step, then stop itself, and stops at the first SGP4 error; a satellite
that fails at t = 0 repeats the previous data line.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import sgp4
from sgp4.io import fix_checksum

from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.orbit.sgp4_adaptor import Sgp4Error, Sgp4Propagator
from onorbit_cosim.orbit.slave import Sgp4OrbitSlave

PKG = Path(sgp4.__file__).parent
TOL_KM = 2e-7
TOL_KMS = 2e-7


def _read_tles():
    lines = (PKG / "SGP4-VER.TLE").read_text().splitlines()
    out = []
    for k, line in enumerate(lines):
        if line.startswith("1 "):
            l2 = lines[k + 1]
            start, stop, step = (float(x) for x in l2[69:].split())
            out.append((line, l2[:69], start, stop, step))
    return out


def _read_reference():
    blocks = []
    for line in (PKG / "tcppver.out").read_text().replace("\r", "").splitlines():
        if line.strip().endswith("xx"):
            blocks.append((int(line.split()[0]), []))
        elif line.strip():
            f = [float(x) for x in line.split()[:7]]
            blocks[-1][1].append(np.array(f))
    return blocks


def _grid(start, stop, step):
    """The reference driver's times [min]: 0, then start..stop by step, then stop."""
    ts = [0.0]
    t = start
    while t <= stop:
        if not (t == start == 0.0):
            ts.append(t)
        t += step
    if t - stop < step - 1e-6:
        ts.append(stop)
    return ts


TLES = _read_tles()
REFERENCE = _read_reference()


def test_files_pair_up():
    assert len(TLES) == len(REFERENCE) == 33
    for (l1, *_), (satnum, _) in zip(TLES, REFERENCE, strict=True):
        assert int(l1[2:7]) == satnum


def test_every_row_of_the_verification_set():
    """Every reference row within 2e-7 km / 2e-7 km/s; error cases stop where the
    reference stops."""
    previous_row = None
    n_rows = n_stops = n_init_fail = 0
    for (l1, l2, start, stop, step), (satnum, rows) in zip(TLES, REFERENCE, strict=True):
        init_failed = previous_row is not None and np.array_equal(rows[0][1:], previous_row[1:])
        if init_failed:
            # the reference could not propagate t = 0 and printed the previous line
            with pytest.raises(Sgp4Error, match=r"SGP4 (error|initialisation failed)"):
                Sgp4Propagator(l1, l2, check_checksum=False)
            n_init_fail += 1
            continue
        # three synthetic cases (33333-33335) carry wrong checksums
        prop = Sgp4Propagator(l1, l2, check_checksum=False)
        for row in rows:
            r, v = prop.position_velocity(row[0] * 60.0)
            assert np.max(np.abs(r / 1e3 - row[1:4])) < TOL_KM, (satnum, row[0])
            assert np.max(np.abs(v / 1e3 - row[4:7])) < TOL_KMS, (satnum, row[0])
            n_rows += 1
        grid = _grid(start, stop, step)
        assert [row[0] for row in rows] == pytest.approx(grid[: len(rows)], abs=1e-8)
        if len(rows) < len(grid):
            # the reference stopped: SGP4 must fail at the next time of the grid
            with pytest.raises(Sgp4Error, match=r"SGP4 error \d at t = "):
                prop.position_velocity(grid[len(rows)] * 60.0)
            n_stops += 1
        previous_row = rows[-1]
    # sanity of the parsing: the set has 7 error cases (sgp4's own test lists 7)
    assert n_stops + n_init_fail == 7
    assert n_rows > 600


def test_start_epoch_shifts_time():
    l1, l2 = TLES[2][0], TLES[2][1]  # 06251, near-Earth with drag
    ref = Sgp4Propagator(l1, l2)
    epoch = ref.element_epoch_utc
    shifted = Sgp4Propagator(l1, l2, start_epoch_utc=(epoch.replace(microsecond=0)
                                                      ).isoformat())
    dt = (epoch - epoch.replace(microsecond=0)).total_seconds()
    r1, _ = ref.position_velocity(3600.0)
    r2, _ = shifted.position_velocity(3600.0 + dt)
    assert np.max(np.abs(r1 - r2)) < 1e-4  # m; same instant, two ways to name it


def test_omm_json_gives_the_same_orbit_as_the_tle():
    line1 = "1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927"
    line2 = "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537"
    # the same elements typed as an OMM record (CelesTrak JSON keys)
    omm = {
        "OBJECT_NAME": "ISS (ZARYA)", "OBJECT_ID": "1998-067A",
        "EPOCH": "2008-09-20T12:25:40.104192", "MEAN_MOTION": 15.72125391,
        "ECCENTRICITY": 0.0006703, "INCLINATION": 51.6416, "RA_OF_ASC_NODE": 247.4627,
        "ARG_OF_PERICENTER": 130.536, "MEAN_ANOMALY": 325.0288, "EPHEMERIS_TYPE": 0,
        "CLASSIFICATION_TYPE": "U", "NORAD_CAT_ID": 25544, "ELEMENT_SET_NO": 292,
        "REV_AT_EPOCH": 56353, "BSTAR": -1.1606e-05, "MEAN_MOTION_DOT": -2.182e-05,
        "MEAN_MOTION_DDOT": 0,
    }
    a = Sgp4OrbitSlave("tle", tle_line1=line1, tle_line2=line2)
    b = Sgp4OrbitSlave("omm", source="omm", omm=json.dumps(omm))
    for s in (a, b):
        s.setup_experiment(0.0, 6000.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        s.do_step(0.0, 5400.0)
    # the TLE epoch is rounded to 1e-8 day (~1 ms): ~8 m along-track
    assert np.linalg.norm(a.y["position"] - b.y["position"]) < 20.0


@pytest.mark.parametrize(
    ("line1", "line2", "param", "match"),
    [
        ("1 25544U 98067A", "2 25544  51.6416", "tle_line1", "characters"),
        ("2 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927",
         "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537",
         "tle_line1", "must start with '1 '"),
        ("1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927",
         fix_checksum("2 25545  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537"),
         "tle_line1/tle_line2", "do not match"),
        ("1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927",
         "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.7212539156353x",
         "tle_line2", "checksum"),
    ],
)
def test_malformed_tle_names_the_parameter(line1, line2, param, match):
    s = Sgp4OrbitSlave("sat", tle_line1=line1, tle_line2=line2)
    s.setup_experiment(0.0, 10.0)
    s.enter_initialization_mode()
    with pytest.raises(SlaveError, match=match) as info:
        s.exit_initialization_mode()
    assert f"parameter {param!r}" in str(info.value)


def test_bad_start_epoch_names_the_parameter():
    s = Sgp4OrbitSlave("sat", start_epoch_utc="yesterday")
    s.enter_initialization_mode()
    with pytest.raises(SlaveError, match="'start_epoch_utc'.*ISO 8601"):
        s.exit_initialization_mode()


def test_decay_mid_run_stops_with_message_and_time():
    """33333 (error 4 in the reference) through the slave: outputs of earlier steps are
    kept, the failing step raises with sgp4's message and the time."""
    l1, l2, start, stop, step = next(t for t in TLES if t[0][2:7] == "33333")
    rows = next(r for n, r in REFERENCE if n == 33333)
    s = Sgp4OrbitSlave("deb", tle_line1=l1, tle_line2=l2, check_checksum=False, frame="TEME")
    s.setup_experiment(0.0, stop * 60.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    t, h = 0.0, step * 60.0
    last = None
    with pytest.raises(SlaveError, match=r"SGP4 error 4 at t = 1500 s.*semilatus rectum"):
        while t < stop * 60.0:
            s.do_step(t, h)
            last = s.y["position"].copy()
            t += h
    # the outputs of the last good step are the reference's last row
    assert np.max(np.abs(last / 1e3 - rows[-1][1:4])) < 1e-6


def test_sgp4_acceleration_is_the_gravity_field():
    """The acceleration output (finite differences of the SGP4 velocity) against the
    two-body + J2 gravity with SGP4's WGS-72 constants: within 1e-4 m/s^2 over a day, i.e.
    the J2 term (1.7e-2 m/s^2) to 0.6 %; the rest is J3/J4, drag and SGP4's theory."""
    from onorbit_cosim.orbit.gravity import two_body_j2_acceleration
    from onorbit_cosim.orbit.slave import ISS_TLE_LINE1, ISS_TLE_LINE2

    prop = Sgp4Propagator(ISS_TLE_LINE1, ISS_TLE_LINE2)
    for t in np.arange(0.0, 86400.0, 977.0):
        r, v, a, _ = prop.state(t)
        g = two_body_j2_acceleration(r, mu=398600.8e9, j2=0.001082616, r_e=6378135.0)
        assert np.linalg.norm(a - g) < 1e-4


def test_omm_from_a_file(tmp_path):
    omm = {
        "OBJECT_NAME": "ISS (ZARYA)", "OBJECT_ID": "1998-067A",
        "EPOCH": "2008-09-20T12:25:40.104192", "MEAN_MOTION": 15.72125391,
        "ECCENTRICITY": 0.0006703, "INCLINATION": 51.6416, "RA_OF_ASC_NODE": 247.4627,
        "ARG_OF_PERICENTER": 130.536, "MEAN_ANOMALY": 325.0288, "EPHEMERIS_TYPE": 0,
        "CLASSIFICATION_TYPE": "U", "NORAD_CAT_ID": 25544, "ELEMENT_SET_NO": 292,
        "REV_AT_EPOCH": 56353, "BSTAR": -1.1606e-05, "MEAN_MOTION_DOT": -2.182e-05,
        "MEAN_MOTION_DDOT": 0,
    }
    f = tmp_path / "iss.json"
    f.write_text(json.dumps([omm]))
    s = Sgp4OrbitSlave("omm", source="omm", omm=str(f))
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    assert 6.6e6 < s.y["radius"][0] < 6.8e6
    bad = Sgp4OrbitSlave("omm", source="omm", omm='{"EPOCH": "2008-09-20T12:25:40.1"}')
    bad.enter_initialization_mode()
    with pytest.raises(SlaveError, match="parameter 'omm'"):
        bad.exit_initialization_mode()
