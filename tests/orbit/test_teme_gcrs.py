"""TEME -> GCRS (issue 17, point 2) against Vallado's published case and astropy, and the
scenario epoch's time scales against the same published case.

Published truth: Vallado, Crawford, Hujsak & Kelso (2006), "Revisiting Spacetrack Report
#3", AIAA 2006-6753, App. C (also Vallado, *Fundamentals of Astrodynamics*, Example 3-15):
the TEME state of 2004-04-06 07:51:28.386009 UTC, UT1 - UTC = -0.4399619 s, EOP nutation
corrections ddpsi = -0.052195", ddeps = -0.003875", and its GCRF position.
"""

from __future__ import annotations

import numpy as np
import pytest

from onorbit_cosim.orbit.epoch import Epoch, EpochError
from onorbit_cosim.orbit.frames import (
    TemeToGcrs,
    teme_to_gcrs_matrix,
    teme_to_gcrs_matrix_fk5,
)
from onorbit_cosim.orbit.slave import Sgp4OrbitSlave

EPOCH = "2004-04-06T07:51:28.386009Z"
R_TEME = np.array([5094.18016210, 6127.64465950, 6380.34453270]) * 1e3  # m
V_TEME = np.array([-4.746131487, 0.785818041, 5.531931288]) * 1e3  # m/s
R_GCRF = np.array([5102.5089579, 6123.0114007, 6378.1369282]) * 1e3  # m (published)
JD_TT = 2453101.828154745  # published TT Julian date of the example


def test_epoch_time_scales_match_the_published_case():
    e = Epoch.from_utc(EPOCH, dut1=-0.4399619)
    assert sum(e.jd_tt) == pytest.approx(JD_TT, abs=1e-9)  # 0.1 ms
    md = e.metadata()
    assert md["tai_minus_utc_s"] == 32.0  # leap seconds in 2004 (IERS Bulletin C)
    assert md["tt"] == "2004-04-06T07:52:32.570009"  # UTC + 32 s + 32.184 s
    # the bundled IERS-B table (offline) gives UT1 - UTC within 1 ms of Vallado's value
    assert Epoch.from_utc(EPOCH).dut1 == pytest.approx(-0.4399619, abs=1e-3)


def test_epoch_rejects_bad_text():
    with pytest.raises(EpochError, match="ISO 8601"):
        Epoch.from_utc("April 6th")


def test_teme_to_gcrf_fk5_reproduces_vallado_to_1_mm():
    e = Epoch.from_utc(EPOCH, dut1=-0.4399619)
    M = teme_to_gcrs_matrix_fk5(e.jd_tt, ddpsi=-0.052195, ddeps=-0.003875)
    assert np.max(np.abs(M @ R_TEME - R_GCRF)) < 1e-3
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-15)


def test_teme_to_gcrs_iau2006_matches_astropy_and_vallado():
    astropy = pytest.importorskip("astropy")
    from astropy import units as u
    from astropy.coordinates import GCRS, TEME, CartesianRepresentation
    from astropy.time import Time
    from astropy.utils import iers

    assert astropy
    iers.conf.auto_download = False  # offline: the bundled IERS tables only
    e = Epoch.from_utc(EPOCH)
    t = Time(EPOCH.rstrip("Z"), scale="utc")
    teme = TEME(CartesianRepresentation(R_TEME * u.m), obstime=t)
    r_astropy = teme.transform_to(GCRS(obstime=t)).cartesian.xyz.to_value(u.m)
    M = teme_to_gcrs_matrix(e.jd_tt, e.jd_ut1)
    # same chain as astropy (GMST82, ERA, IAU 2006/2000A C matrix): 0.1 mm
    assert np.max(np.abs(M @ R_TEME - r_astropy)) < 1e-4
    # against the published IAU-76/FK5 + EOP-corrections GCRF: the two precession-
    # nutation models differ by ~0.1 mas (4 mm at this radius)
    assert np.max(np.abs(M @ R_TEME - R_GCRF)) < 5e-3


def test_interpolated_matrix_along_a_day():
    conv = TemeToGcrs(Epoch.from_utc(EPOCH))
    for t in (0.0, 123.4, 3599.0, 86399.0):
        assert np.max(np.abs(conv(t) - conv.exact(t))) < 2e-12  # 1.4e-5 m at 7000 km


def test_sgp4_slave_outputs_gcrs_by_default_and_teme_on_request():
    out = {}
    for frame in ("GCRS", "TEME"):
        s = Sgp4OrbitSlave(frame, frame=frame)
        s.setup_experiment(0.0, 100.0)
        s.enter_initialization_mode()
        s.exit_initialization_mode()
        s.do_step(0.0, 60.0)
        out[frame] = {k: v.copy() for k, v in s.y.items()}
        assert s.port("position").frame == frame
    conv = TemeToGcrs(Epoch.from_utc(s.prop.start_epoch_iso))
    M = conv.exact(60.0)
    for k in ("position", "velocity", "acceleration", "angular_momentum"):
        np.testing.assert_allclose(out["GCRS"][k], M @ out["TEME"][k], rtol=1e-11,
                                   atol=1e-9 * np.abs(out["TEME"][k]).max())
    # 2008.7: the rotation is ~8.7 years of precession (50.3"/yr in longitude, 0.12 deg)
    angle = np.degrees(np.arccos((np.trace(M) - 1.0) / 2.0))
    assert 0.10 < angle < 0.14


def test_sgp4_gravity_model_is_a_parameter():
    # the constants of the theory (sgp4.earth_gravity): with WGS-84 instead of WGS-72 the
    # ISS TLE lands 30 m apart after an hour; the slave reproduces sgp4's own WGS-84 run
    from sgp4.api import WGS84, Satrec

    from onorbit_cosim.orbit.slave import ISS_TLE_LINE1, ISS_TLE_LINE2

    s = Sgp4OrbitSlave("g", gravity_model="wgs84", frame="TEME")
    s.setup_experiment(0.0, 4000.0)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    s.do_step(0.0, 3600.0)
    sat = Satrec.twoline2rv(ISS_TLE_LINE1, ISS_TLE_LINE2, WGS84)
    err, r, _ = sat.sgp4_tsince(60.0)
    np.testing.assert_allclose(s.y["position"], np.array(r) * 1e3, rtol=0, atol=1e-6)
