"""``onorbit-cosim describe SCENARIO --graph``: the wiring drawn by Graphviz.

Truth: the bundled scenario file read with PyYAML (not our scenario loader) and the SVG
read with ElementTree (Graphviz writes one <g class="node"> per node and one
<g class="edge"> per edge, each with a <title>).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from onorbit_cosim.cli import main as cli_main

SCEN = Path(__file__).resolve().parents[1] / "onorbit_cosim/scenarios/humanoid-visual-servoing.yaml"
SVG = "{http://www.w3.org/2000/svg}"


def test_graph_svg_slaves_connections_rates(tmp_path):
    data = yaml.safe_load(SCEN.read_text())
    out = tmp_path / "wiring.svg"
    assert cli_main(["describe", str(SCEN), "--graph", str(out)]) == 0
    root = ET.parse(out).getroot()
    groups = {cls: [g for g in root.iter(f"{SVG}g") if g.get("class") == cls]
              for cls in ("node", "edge")}
    nodes = {g.find(f"{SVG}title").text for g in groups["node"]}
    assert nodes == set(data["slaves"])
    pairs = {tuple(re.match(r"\s*([\w-]+)\.\S+\s*->\s*([\w-]+)\.", c).groups())
             for c in data["connections"]}
    edges = {tuple(g.find(f"{SVG}title").text.replace("&#45;", "-").split("->"))
             for g in groups["edge"]}
    assert edges == pairs
    texts = {g.find(f"{SVG}title").text: " ".join(t.text or "" for t in g.iter(f"{SVG}text"))
             for g in groups["node"]}
    for name, s in data["slaves"].items():
        step = s.get("step", data["master"]["step"])
        hz = 1.0 / step
        want = f"{hz / 1000:g} kHz" if hz >= 1000 else f"{hz:g} Hz"
        assert want in texts[name], (name, texts[name])
    assert "frames 30 Hz" in texts["cam"]


def test_graph_bad_format(tmp_path, capsys):
    assert cli_main(["describe", str(SCEN), "--graph", str(tmp_path / "x.jpeg")]) == 2
    assert "unknown picture format 'jpeg'" in capsys.readouterr().err
    assert cli_main(["describe", str(SCEN), "--graph", str(tmp_path / "x.dot")]) == 0
    assert (tmp_path / "x.dot").read_text().startswith("digraph")
