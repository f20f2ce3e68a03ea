"""From a campaign to its runs: grid points x samples, each with its overrides and seeds.

Determinism: sample ``i`` draws from ``numpy.random.SeedSequence(seed, spawn_key=(i,))``, so
a run's values depend only on the campaign seed, the sample index and the campaign's
definition, not on how many runs there are, in which order they run or on which worker.
Dispersions are drawn in the order of the file (each key its own child stream), so adding a
key does not change the draws of the others. A run's ID (``g003-s0007``) names its grid
point and sample; its folder is ``runs/<id>``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from .spec import Campaign


@dataclass(frozen=True)
class RunPlan:
    run_id: str
    grid_index: int
    sample: int
    values: dict[str, Any]  # override key -> value (grid, dispersions and seeds)
    overrides: tuple[str, ...]  # the campaign's fixed `set`, then one key=value per value

    def digest(self) -> str:
        """What the run does, hashed: a finished run is reused only if this matches."""
        return hashlib.sha256(json.dumps(self.overrides).encode()).hexdigest()[:16]


def _stream(seed: int, sample: int, k: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample, k)))


def draw(dispersion, rng: np.random.Generator) -> Any:
    """One value of a dispersion (a float, or a list for vector bounds)."""
    d = dispersion
    if d.dist == "choice":
        i = rng.choice(len(d.values), p=d.weights)
        return d.values[int(i)]
    fields = [f for f in ("mean", "std", "low", "high") if hasattr(d, f)]
    arrs = np.broadcast_arrays(*[np.atleast_1d(np.asarray(getattr(d, f), float))
                                 for f in fields])
    p = dict(zip(fields, arrs, strict=True))
    n = arrs[0].size
    if d.dist == "normal":
        x = p["mean"] + p["std"] * rng.standard_normal(n)
    elif d.dist == "uniform":
        x = p["low"] + (p["high"] - p["low"]) * rng.random(n)
    elif d.dist == "log_uniform":
        lo, hi = np.log(p["low"]), np.log(p["high"])
        x = np.exp(lo + (hi - lo) * rng.random(n))
    elif d.dist == "truncated_normal":
        from scipy.stats import truncnorm

        a = (p["low"] - p["mean"]) / p["std"]
        b = (p["high"] - p["mean"]) / p["std"]
        x = truncnorm.ppf(rng.random(n), a, b, loc=p["mean"], scale=p["std"])
    else:  # pragma: no cover - the schema admits no other
        raise ValueError(d.dist)
    vector = any(isinstance(getattr(d, f), list) for f in fields)
    return [float(v) for v in x] if vector else float(x[0])


def sample_values(camp: Campaign, sample: int) -> dict[str, Any]:
    """The dispersed values and seeds of one sample (the same at every grid point)."""
    spec = camp.spec
    out: dict[str, Any] = {}
    for k, (key, d) in enumerate(spec.dispersions.items()):
        out[key] = draw(d, _stream(spec.seed, sample, k))
    base = len(spec.dispersions)
    for k, key in enumerate(spec.seeds):
        out[key] = int(_stream(spec.seed, sample, base + k).integers(0, 2**31 - 1))
    return out


def grid_points(camp: Campaign) -> list[dict[str, Any]]:
    keys = list(camp.spec.grid)
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(camp.spec.grid[k] for k in keys))]


def _as_override(key: str, value: Any) -> str:
    return f"{key}={json.dumps(value)}"


def plan(camp: Campaign) -> list[RunPlan]:
    """Every run of the campaign, grid point major, sample minor."""
    samples = [sample_values(camp, i) for i in range(camp.spec.samples)]
    runs = []
    for g, point in enumerate(grid_points(camp)):
        for i, drawn in enumerate(samples):
            values = {**point, **drawn}
            ov = tuple(camp.spec.set) + tuple(_as_override(k, v) for k, v in values.items())
            runs.append(RunPlan(f"g{g:03d}-s{i:04d}", g, i, values, ov))
    return runs
