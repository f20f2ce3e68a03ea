"""``master.epoch`` (issue 17, point 1): the slaves that need absolute time get it, the
summary and the Parquet metadata carry it in every time scale, bad text is a clear error."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

import onorbit_cosim
from onorbit_cosim.scenario import ScenarioError, build, load_scenario

SCEN = {
    "name": "epoch-check",
    "slaves": {
        "sgp4": {"type": "sgp4_orbit"},
        "num": {"type": "numerical_orbit", "parameters": {"sun": True, "zonal_degree": 2}},
    },
    "master": {"step": 60.0, "stop_time": 120.0, "epoch": "2008-09-21T00:00:00Z"},
    "record": {"signals": ["sgp4.position", "num.position"]},
}


def test_epoch_reaches_the_slaves_and_the_results(tmp_path):
    built = build(load_scenario(SCEN))
    assert built.slaves["sgp4"].p["start_epoch_utc"] == "2008-09-21T00:00:00Z"
    assert built.slaves["num"].p["epoch_utc"] == "2008-09-21T00:00:00Z"
    res = onorbit_cosim.run(SCEN, out=tmp_path / "r")
    ep = res.summary["epoch"]
    assert ep["utc"] == "2008-09-21T00:00:00Z"
    assert ep["tai_minus_utc_s"] == 33.0  # 2006-01-01 .. 2008-12-31 (IERS Bulletin C)
    assert ep["tt"] == "2008-09-21T00:01:05.184000"
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["epoch"] == ep
    files = sorted((tmp_path / "r" / "signals").rglob("*.parquet"))
    md = pq.read_schema(files[0]).metadata
    assert json.loads(md[b"epoch"])["utc"] == ep["utc"]
    t, _ = res.signal("sgp4.position")
    np.testing.assert_allclose(t, [0.0, 60.0, 120.0])  # seconds since the epoch


def test_an_explicit_slave_epoch_wins_and_bad_text_is_an_error():
    scen = json.loads(json.dumps(SCEN))
    scen["slaves"]["sgp4"]["parameters"] = {"start_epoch_utc": "2008-09-20T12:00:00Z"}
    assert build(load_scenario(scen)).slaves["sgp4"].p["start_epoch_utc"].startswith(
        "2008-09-20T12")
    scen["master"]["epoch"] = "next tuesday"
    with pytest.raises(ScenarioError, match="epoch.*ISO 8601"):
        load_scenario(scen)
