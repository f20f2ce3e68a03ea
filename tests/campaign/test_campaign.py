"""Campaigns: Dask execution against the same runs made one by one, resume, failures,
Ctrl-C, the file's error messages, and the sampling against scipy's distributions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from scipy import stats

import onorbit_cosim
from onorbit_cosim.campaign import load_campaign, plan, ranking, summarize
from onorbit_cosim.campaign.plan import draw, sample_values
from onorbit_cosim.campaign.report import mean_interval
from onorbit_cosim.campaign.spec import CampaignSpec
from onorbit_cosim.cli import main as cli

BASE = {
    "name": "osc",
    "scenario": "coupled-oscillators",
    "set": ["master.stop_time=0.5"],
    "samples": 3,
    "seed": 11,
    "grid": {"master.algorithm": ["jacobi", "gauss-seidel"]},
    "dispersions": {
        "mass1.x0": {"dist": "normal", "mean": [1.0, 0.0], "std": [0.2, 0.05]},
        "mass2.substeps": {"dist": "choice", "values": [5, 10, 20]},
    },
    "metrics": ["x1_final", "x2_final"],
}


def _write(tmp_path, data, name="c.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def test_dask_runs_equal_the_same_runs_made_one_by_one(tmp_path):
    """2 local Dask workers give bit-identical metrics to plain onorbit_cosim.run calls with
    each run's overrides (the independent path), and resuming runs nothing."""
    f = _write(tmp_path, BASE)
    res = onorbit_cosim.campaign(f, out=tmp_path / "camp", workers=2)
    t = res.table
    assert res.status == "ok" and len(t) == 6 and (t["status"] == "ok").all()
    for run in plan(load_campaign(f)):
        alone = onorbit_cosim.run("coupled-oscillators", out=tmp_path / "alone" / run.run_id,
                                  set=list(run.overrides))
        row = t[t["run_id"] == run.run_id].iloc[0]
        for m in ("x1_final", "x2_final"):
            assert row[m] == alone.summary["metrics"][m], (run.run_id, m)
    # the grid points of one sample share its draws (common random numbers)
    s0 = t[t["sample"] == 0]
    assert s0["mass2.substeps"].nunique() == 1
    assert len({tuple(v) for v in s0["mass1.x0"]}) == 1

    stamp = {p: p.stat().st_mtime_ns for p in (tmp_path / "camp" / "runs").glob("*/summary.json")}
    again = onorbit_cosim.campaign(f, out=tmp_path / "camp", workers=2)
    assert again.ran == 0 and again.skipped == 6
    assert {p: p.stat().st_mtime_ns for p in stamp} == stamp
    assert again.table.drop(columns=["wall_time_s"]).equals(t.drop(columns=["wall_time_s"]))

    # the next campaign of this process runs on the same (warm) local cluster, with the
    # same numbers as in this process
    from onorbit_cosim.campaign.run import _local

    client = _local["client"]
    g = _write(tmp_path, dict(BASE, set=["master.stop_time=0.25"]), "g.yaml")
    on_dask = onorbit_cosim.campaign(g, out=tmp_path / "g2", workers=2).table
    here = onorbit_cosim.campaign(g, out=tmp_path / "g0", workers=0).table
    assert _local["client"] is client
    for m in ("x1_final", "x2_final"):
        assert np.array_equal(on_dask[m], here[m]), m


def test_failing_run_is_recorded_and_the_others_go_on(tmp_path):
    data = dict(BASE, samples=1, dispersions={}, grid={"master.step": [0.01, -1.0, 0.005]})
    res = onorbit_cosim.campaign(_write(tmp_path, data), out=tmp_path / "c", workers=0)
    t = res.table.set_index("run_id")
    assert list(t["status"]) == ["ok", "failed", "ok"]
    assert "master.step" in t.loc["g001-s0000", "error"]
    assert math.isfinite(t.loc["g002-s0000", "x1_final"])


def test_interrupt_keeps_finished_runs_and_resume_completes(tmp_path):
    f = _write(tmp_path, dict(BASE, grid={}))
    calls = []

    def stop_after_two(done, failed, running, total):
        calls.append(done)
        if done == 2:
            raise KeyboardInterrupt

    res = onorbit_cosim.campaign(f, out=tmp_path / "c", workers=0, progress=stop_after_two)
    assert res.status == "interrupted" and len(res.table) == 2
    assert len(onorbit_cosim.campaign.read_table(tmp_path / "c")) == 2
    rest = onorbit_cosim.campaign(f, out=tmp_path / "c", workers=0)
    assert rest.ran == 1 and rest.skipped == 2 and len(rest.table) == 3


def test_changed_campaign_reruns_only_changed_runs(tmp_path):
    f = _write(tmp_path, dict(BASE, grid={}))
    onorbit_cosim.campaign(f, out=tmp_path / "c", workers=0)
    f = _write(tmp_path, dict(BASE, grid={}, set=["master.stop_time=0.25"]))
    res = onorbit_cosim.campaign(f, out=tmp_path / "c", workers=0)
    assert res.ran == 3 and res.skipped == 0


def test_plan_is_deterministic_and_independent_of_size(tmp_path):
    a = plan(load_campaign(dict(BASE, samples=3)))
    b = plan(load_campaign(dict(BASE, samples=5)))
    assert [r.values for r in a if r.grid_index == 0] == \
        [r.values for r in b if r.grid_index == 0][:3]
    assert plan(load_campaign(dict(BASE, samples=3))) == a
    other = plan(load_campaign(dict(BASE, samples=3, seed=12)))
    assert other[0].values["mass1.x0"] != a[0].values["mass1.x0"]
    # adding a dispersion leaves the draws of the others unchanged
    more = dict(BASE, dispersions={**BASE["dispersions"],
                                   "mass2.x0": {"dist": "uniform", "low": [0, 0], "high": [1, 1]}})
    c = load_campaign(more)
    assert sample_values(c, 1)["mass1.x0"] == sample_values(load_campaign(BASE), 1)["mass1.x0"]


def _dist(d):
    return CampaignSpec.model_validate({"scenario": "x", "dispersions": {"a.b": d}}
                                       ).dispersions["a.b"]


@pytest.mark.parametrize("d, ref", [
    ({"dist": "normal", "mean": 2.0, "std": 0.5}, stats.norm(2.0, 0.5)),
    ({"dist": "uniform", "low": -1.0, "high": 3.0}, stats.uniform(-1.0, 4.0)),
    ({"dist": "log_uniform", "low": 1e-3, "high": 10.0}, stats.loguniform(1e-3, 10.0)),
    ({"dist": "truncated_normal", "mean": 1.0, "std": 0.2, "low": 0.9, "high": 1.5},
     stats.truncnorm((0.9 - 1.0) / 0.2, (1.5 - 1.0) / 0.2, loc=1.0, scale=0.2)),
])
def test_draws_follow_scipy_distributions(d, ref):
    """4000 draws (a vector dispersion draws element by element) pass a KS test against
    scipy.stats' distribution at the 1e-3 level; truncation bounds hold exactly."""
    n = 4000
    vec = {k: ([v] * n if k not in ("dist",) else v) for k, v in d.items()}
    x = np.array(draw(_dist(vec), np.random.default_rng(5)))
    assert x.shape == (n,)
    assert stats.kstest(x, ref.cdf).pvalue > 1e-3
    if "low" in d:
        assert x.min() >= d["low"] and x.max() <= d["high"]


def test_choice_weights():
    c = _dist({"dist": "choice", "values": ["a", "b"], "weights": [0.2, 0.8]})
    rng = np.random.default_rng(3)
    x = [draw(c, rng) for _ in range(5000)]
    # binomial: 5000 * 0.2 = 1000 'a', sd 28: 5 sd
    assert abs(x.count("a") - 1000) < 140


def test_interval_matches_scipy_t_interval():
    x = np.array([1.0, 2.5, 1.7, 3.1, 2.2, 1.9])
    m, s, lo, hi = mean_interval(x)
    ref = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert m == pytest.approx(x.mean()) and s == pytest.approx(x.std(ddof=1))
    assert (lo, hi) == pytest.approx(ref, rel=1e-12)


def test_ranking_ties_overlapping_intervals():
    import pandas as pd

    rng = np.random.default_rng(0)
    rows = [{"law": law, "status": "ok", "e": v}
            for law, mu in ((1, 1.0), (2, 2.0), (3, 2.02), (4, 5.0))
            for v in mu + 0.05 * rng.standard_normal(20)]
    st = summarize(pd.DataFrame(rows), ["law"], ["e"])
    assert ranking(st, "e", "law") == [[1], [2, 3], [4]]


@pytest.mark.parametrize("patch, expect", [
    ({"sampels": 3}, ["c.yaml:", "unknown key 'sampels'", "did you mean 'samples'"]),
    ({"dispersions": {"mass1.x0": {"dist": "gauss", "mean": 0, "std": 1}}},
     ["dispersions.mass1.x0", "gauss"]),
    ({"dispersions": {"mass1.substeps": {"dist": "uniform", "low": 3, "high": 1}}},
     ["c.yaml:", "dispersions.mass1.substeps", "low < high"]),
    ({"dispersions": {"mass1.x0": {"dist": "normal", "mean": 0, "std": -1}}},
     ["dispersions.mass1.x0.std", ">= 0"]),
    ({"grid": {"mass3.x0": [1, 2]}}, ["grid.mass3.x0", "no slave 'mass3'"]),
    ({"metrics": ["x3_final"]}, ["metrics.0", "no metric 'x3_final'"]),
    ({"samples": 0}, ["samples", "greater than or equal to 1"]),
    ({"seeds": ["master.algorithm"], "grid": {"master.algorithm": ["jacobi"]}},
     ["seeds.master.algorithm", "set by one section only"]),
])
def test_bad_campaign_file_exit_2_with_line_and_key(tmp_path, capsys, patch, expect):
    f = _write(tmp_path, {**BASE, **patch})
    assert cli(["campaign", "run", str(f), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    for e in expect:
        assert e in err, err
    assert "Traceback" not in err


def test_missing_campaign_file(tmp_path, capsys):
    assert cli(["campaign", "run", str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml: cannot read" in capsys.readouterr().err


def test_report_prints_groups_and_writes_figures(tmp_path, capsys):
    f = _write(tmp_path, dict(BASE, samples=2))
    assert cli(["campaign", "run", str(f), "--out", str(tmp_path / "c"), "--workers", "0",
                "--quiet"]) == 0
    assert cli(["campaign", "report", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "gauss-seidel" in out and "x1_final" in out and "95% interval" in out
    assert sorted(p.name for p in (tmp_path / "c" / "figures").glob("*.png")) == \
        ["x1_final.png", "x2_final.png"]
    plan_json = json.loads((tmp_path / "c" / "plan.json").read_text())
    assert len(plan_json) == 4 and plan_json[0]["run_id"] == "g000-s0000"


@pytest.mark.parametrize("name", __import__(
    "onorbit_cosim.campaign.spec", fromlist=["bundled_campaigns"]).bundled_campaigns())
def test_bundled_campaigns_are_valid(name):
    """Every bundled campaign loads and names slaves and metrics of its scenario."""
    from onorbit_cosim.campaign.spec import check_against_scenario

    camp = load_campaign(name)
    check_against_scenario(camp)
    runs = plan(camp)
    assert len(runs) == camp.spec.samples * max(1, math.prod(len(v) for v in
                                                             camp.spec.grid.values()))


def test_readme_campaign_example_is_valid():
    """The README's campaign example loads and matches its scenario (docs = code)."""
    import re
    from pathlib import Path

    from onorbit_cosim.campaign.spec import check_against_scenario

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    sec = text[text.index("## Campaigns"):]
    block = re.search(r"```yaml\n(.*?)```", sec, re.S).group(1)
    camp = load_campaign(yaml.safe_load(block))
    check_against_scenario(camp)
    assert len(plan(camp)) == 10 * 4 * 3
