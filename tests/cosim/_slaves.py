"""Small Python slaves used by the FMU export tests (importable as tests.cosim._slaves or,
from an exported FMU, through the module path given to build_fmu)."""

from __future__ import annotations

import math

import numpy as np

from onorbit_cosim.cosim.slave import Param, Port, Slave, SlaveError


class ExactDecay(Slave):
    """x' = -a x + u, advanced exactly for a held input (closed form per step).

    ============  =========  ====  =====  ==============================================
    name          direction  size  unit   meaning
    ============  =========  ====  =====  ==============================================
    u             input      1     1/s    additive input, held over a step
    x             output     1     1      state
    xs            output     3     1      x * weights (a vector port)
    y             output     1     1      gain * u (direct feedthrough from u)
    poly_t        output     1     1      polynomial ``poly`` evaluated at t (numpy order)
    ============  =========  ====  =====  ==============================================
    """

    type_name = "test_exact_decay"
    parameters = (
        Param("a", 1.0, "1/s", "decay rate"),
        Param("x0", 1.0, "1", "initial value"),
        Param("gain", 2.0, "1", "feedthrough gain"),
        Param("weights", np.array([1.0, 2.0, 3.0]), "1", "weights of xs", size=3),
        Param("poly", np.array([0.0]), "1", "polynomial coefficients (any length)"),
        Param("fail_at", 1e300, "s", "raise SlaveError in a step starting at t >= fail_at"),
        Param("h_max", 1e300, "s", "reject steps longer than this"),
        Param("n_extra", 0, "1", "size of the extra output (structural)"),
    )
    can_get_set_state = True

    def ports(self):
        ps = [
            Port("u", "input", 1, "1/s", "additive input"),
            Port("x", "output", 1, "1", "state"),
            Port("xs", "output", 3, "1", "x * weights"),
            Port("y", "output", 1, "1", "gain * u", depends_on=("u",)),
            Port("poly_t", "output", 1, "1", "poly(t)"),
        ]
        if self.p["n_extra"] > 0:
            ps.append(Port("extra", "output", self.p["n_extra"], "1", "t * (1..n)"))
        return ps

    def initialize(self, t0):
        if self.p["a"] <= 0:
            raise SlaveError(f"slave {self.name!r}: parameter 'a' must be > 0, got {self.p['a']}")
        self.x = float(self.p["x0"])
        self._write(t0)

    def _write(self, t):
        self.y["x"][0] = self.x
        self.y["xs"][:] = self.x * np.asarray(self.p["weights"])
        self.y["poly_t"][0] = np.polyval(np.atleast_1d(self.p["poly"]), t)
        if "extra" in self.y:
            self.y["extra"][:] = t * np.arange(1, self.p["n_extra"] + 1)
        self.output(t)

    def output(self, t):
        self.y["y"][0] = self.p["gain"] * self.u["u"][0]

    def step(self, t, h):
        if t >= self.p["fail_at"]:
            raise SlaveError(f"slave {self.name!r}: deliberate failure at t = {t!r}")
        if h > self.p["h_max"]:
            return False
        a, u = self.p["a"], self.u["u"][0]
        e = math.exp(-a * h)
        self.x = self.x * e + u / a * (1.0 - e)
        self._write(t + h)
        return True


class PyGain(Slave):
    """y = k u, pure Python arithmetic (measures the FMU wrapper's own cost).

    ====  =========  ====  ====  ==========================
    name  direction  size  unit  meaning
    ====  =========  ====  ====  ==========================
    u     input      1     1     input
    y     output     1     1     k u (direct feedthrough)
    ====  =========  ====  ====  ==========================
    """

    type_name = "test_py_gain"
    parameters = (Param("k", 2.0, "1", "gain"),)
    can_get_set_state = True

    def ports(self):
        return [Port("u", "input", 1, "1", "input"),
                Port("y", "output", 1, "1", "k u", depends_on=("u",))]

    def initialize(self, t0):
        self.output(t0)

    def output(self, t):
        self.y["y"][0] = self.p["k"] * self.u["u"][0]

    def step(self, t, h):
        self.output(t + h)
        return True
