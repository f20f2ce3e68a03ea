"""The command line: exit codes, one clear message, no traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import yaml

EXE = [sys.executable, "-m", "onorbit_cosim.cli"]


def cli(*args, cwd=None):
    return subprocess.run([*EXE, *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_help_on_every_command():
    for cmd in ([], ["run"], ["list"], ["describe"], ["plot"], ["book"], ["ssp"]):
        p = cli(*cmd, "--help")
        assert p.returncode == 0 and "usage:" in p.stdout


def test_run_bundled_scenario_with_plot(tmp_path):
    out = tmp_path / "res"
    p = cli("run", "coupled-oscillators", "--out", str(out), "--plot", "--set",
            "master.stop_time=1.0")
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["simulated_time"] == 1.0
    assert (out / "figures" / "positions.png").is_file()
    p = cli("plot", str(out))
    assert p.returncode == 0 and "figure" in p.stdout


def test_bad_input_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"slaves": {"a": {"type": "sinee"}}}))
    for args in (["run", str(bad)], ["run", "no-such-scenario"],
                 ["run", "coupled-oscillators", "--set", "mass1.nope=1"],
                 ["describe", str(tmp_path / "missing.fmu")]):
        p = cli(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert "Traceback" not in p.stderr and p.stderr.startswith("onorbit-cosim: error:")
        assert len(p.stderr.strip().splitlines()) <= 6


def test_run_failure_exits_1_and_keeps_records(tmp_path):
    scen = tmp_path / "fail.yaml"
    support = Path(__file__).resolve().parent / "support"
    scen.write_text(yaml.safe_dump({
        "slaves": {"f": {"type": "cosim_test_slaves:FailAt", "parameters": {"t_fail": 0.5}}},
        "master": {"step": 0.1, "stop_time": 1.0},
        "record": {"signals": ["f.y"]},
    }))
    out = tmp_path / "o"
    env_path = f"PYTHONPATH={support}"
    p = subprocess.run(["env", env_path, *EXE, "run", str(scen), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr
    assert "failed at t = 0.5 s" in p.stderr and "Traceback" not in p.stderr
    import onorbit_cosim

    t, y = onorbit_cosim.open_result(out).signal("f.y")
    assert t[-1] == 0.5 and y[-1] == 0.5


def test_list_and_describe():
    p = cli("list")
    assert p.returncode == 0 and "coupled-oscillators" in p.stdout and "linear_system" in p.stdout
    p = cli("describe", "coupled-oscillators")
    assert p.returncode == 0 and "mass1" in p.stdout and "input" in p.stdout
