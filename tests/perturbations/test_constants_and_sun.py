"""The perturbation slave's constants as parameters and its Sun from the epoch
(issue 17, points 3 and 6)."""

from __future__ import annotations

import numpy as np
import pytest

from onorbit_cosim.cosim.slave import SlaveError
from onorbit_cosim.perturbations.slave import PerturbationSlave

INERTIA = np.diag([2.0, 3.0, 4.0]).ravel().tolist()
R_REF = [7.0e6, 0.0, 0.0]


def make(**params):
    s = PerturbationSlave("pert", n_links=1, masses=[10.0], inertias=INERTIA, **params)
    s.setup_experiment(0.0, 10.0)
    s.enter_initialization_mode()
    s.set_start_values({"position": R_REF, "link_com_position": [0.0, 0.0, 10.0]})
    s.exit_initialization_mode()
    return s


def test_mu_scales_the_differential_gravity_and_the_torque_exactly():
    mu72 = 3.986008e14  # WGS-72, another tool's constant
    a, b = make(), make(mu=mu72)
    ratio = mu72 / a.p["mu"]
    np.testing.assert_allclose(b.y["link_force"], ratio * a.y["link_force"], rtol=1e-12)
    # a link 10 m above the reference along -y of the radial: tidal force m mu/r^3 (-rho)
    assert b.y["link_force"][2] == pytest.approx(-10.0 * mu72 / 7.0e6**3 * 10.0, rel=1e-5)


def test_j2_coefficient_and_radius_are_used():
    base = make(j2=True, differential_gravity="off")
    zero = make(j2=True, differential_gravity="off", j2_coef=0.0)
    assert np.all(zero.y["link_force"] == 0.0) and np.any(base.y["link_force"] != 0.0)
    big = make(j2=True, differential_gravity="off", r_e=2 * 6378137.0)
    np.testing.assert_allclose(big.y["link_force"], 4.0 * base.y["link_force"], rtol=1e-9)
    with pytest.raises(SlaveError, match="'mu' and 'r_e' must be > 0"):
        make(mu=-1.0)


def _ecliptic_of_date_to_gcrs(lon_deg, epoch):
    """Unit vector of ecliptic longitude ``lon_deg`` (true ecliptic and equinox of date),
    latitude 0, in GCRS axes: astropy's own frame transformation, offline."""
    from astropy import units as u
    from astropy.coordinates import GCRS, GeocentricTrueEcliptic
    from astropy.time import Time
    from astropy.utils import iers

    iers.conf.auto_download = False
    t = Time(epoch.rstrip("Z"), scale="utc")
    c = GeocentricTrueEcliptic(lon=lon_deg * u.deg, lat=0 * u.deg, distance=1 * u.au,
                               obstime=t, equinox=t).transform_to(GCRS(obstime=t))
    xyz = c.cartesian.xyz.to_value(u.au)
    return xyz / np.linalg.norm(xyz)


@pytest.mark.parametrize("epoch, lon_deg", [
    # the March equinox and the June solstice of 2024 (USNO, "Earth's Seasons and
    # Apsides"): the Sun's apparent ecliptic longitude of date is 0 and 90 deg
    ("2024-03-20T03:06:00Z", 0.0),
    ("2024-06-20T20:51:00Z", 90.0),
])
def test_srp_sun_direction_from_the_epoch(epoch, lon_deg):
    s = make(differential_gravity="off", gravity_gradient=False, srp=True, srp_area=[1.0],
             epoch_utc=epoch)
    f = s.y["link_force"][:3]
    sun_hat = _ecliptic_of_date_to_gcrs(lon_deg, epoch)
    # SRP pushes away from the Sun. Differences: the instants rounded to the minute
    # (7e-4 deg), the parallax of the reference point (3e-3 deg), the geometric direction
    # used here against the apparent one (aberration, 5.7e-3 deg): 0.012 deg at most
    cos = -f @ sun_hat / np.linalg.norm(f)
    assert np.degrees(np.arccos(min(cos, 1.0))) < 0.012
    fixed = make(differential_gravity="off", gravity_gradient=False, srp=True,
                 srp_area=[1.0], epoch_utc=epoch, sun_from="parameter",
                 sun_direction=[0.0, 0.0, 1.0])
    assert fixed.y["link_force"][2] < 0.0 and abs(fixed.y["link_force"][0]) < 1e-20


def test_sun_from_epoch_without_an_epoch_is_an_error():
    with pytest.raises(SlaveError, match="'epoch_utc'.*master.epoch"):
        make(srp=True, srp_area=[1.0], sun_from="epoch")
