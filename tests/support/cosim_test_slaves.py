"""Python slaves used only by the tests of the co-simulation core."""

from __future__ import annotations

import numpy as np

from onorbit_cosim.cosim.slave import Param, Port, Slave, SlaveError


class FailAt(Slave):
    """Integrates y' = 1 and raises at t >= t_fail (a slave that fails mid-run)."""

    type_name = "test_fail_at"
    parameters = (Param("t_fail", 0.5, unit="s"),)

    def ports(self):
        return [Port("y", "output", 1, "s", "time")]

    def initialize(self, t0):
        self.y["y"][0] = t0

    def step(self, t, h):
        if t + h > self.p["t_fail"] + 1e-12:
            raise SlaveError(f"slave {self.name!r}: simulated fault at t = {t + h:g} s")
        self.y["y"][0] = t + h


class Rejecting(Slave):
    """x' = -x (exact update); rejects any step longer than h_max (like fmi2Discard)."""

    type_name = "test_rejecting"
    can_get_set_state = True
    parameters = (Param("h_max", 0.01, unit="s"), Param("x0", 1.0))

    def ports(self):
        return [Port("x", "output", 1, "1", "state")]

    def initialize(self, t0):
        self.x = self.p["x0"]
        self.y["x"][0] = self.x
        self.rejections = 0

    def step(self, t, h):
        if h > self.p["h_max"] * (1 + 1e-12):
            self.rejections += 1
            return False
        self.x *= np.exp(-h)
        self.y["x"][0] = self.x
        return True


class Counter(Slave):
    """Counts its steps and outputs its own time (multi-rate checks)."""

    type_name = "test_counter"
    can_get_set_state = True

    def ports(self):
        return [Port("t", "output", 1, "s", "slave time"), Port("n", "output", 1, "1", "steps"),
                Port("u", "input", 1, "1", "any input", start=0.0),
                Port("u_seen", "output", 1, "1", "input seen at the last step")]

    def initialize(self, t0):
        self.y["t"][0] = t0

    def step(self, t, h):
        self.y["u_seen"][0] = self.u["u"][0]
        self.y["t"][0] = t + h
        self.y["n"][0] += 1


class NoStart(Slave):
    """An input without a start value (must be connected)."""

    type_name = "test_no_start"

    def ports(self):
        return [Port("u", "input", 1, "1", "must be connected"), Port("y", "output", 1)]

    def step(self, t, h):
        self.y["y"][:] = self.u["u"]


class BadPorts(Slave):
    """A user slave whose ``ports()`` raises a plain exception (a bug in user code)."""

    type_name = "test_bad_ports"

    def ports(self):
        raise TypeError("unsupported operand type(s) for +: 'int' and 'str'")


class TimePort(Slave):
    """A slave with an output port named ``time`` (the recorder's time column name)."""

    type_name = "test_time_port"

    def ports(self):
        return [Port("time", "output", 1, "s", "own clock"), Port("y", "output", 1)]

    def step(self, t, h):
        self.y["time"][0] = t + h
class NaNAt(Slave):
    """y = t, and y[1] becomes NaN (or inf) from t_bad on (a slave that goes non-finite)."""

    type_name = "test_nan_at"
    parameters = (Param("t_bad", 0.3, unit="s"), Param("value", "nan"))

    def ports(self):
        return [Port("y", "output", 2, "s", "time, twice")]

    def initialize(self, t0):
        self.y["y"][:] = t0

    def step(self, t, h):
        self.y["y"][:] = t + h
        if t + h >= self.p["t_bad"] - 1e-12:
            self.y["y"][1] = float(self.p["value"])


class OutputFailAt(Slave):
    """Direct feedthrough y = 2 u whose output computation raises from t_fail on."""

    type_name = "test_output_fail_at"
    parameters = (Param("t_fail", 0.3, unit="s"),)

    def ports(self):
        return [Port("u", "input", 1, "1", "input", start=0.0),
                Port("y", "output", 1, "1", "2 u", depends_on=("u",))]

    def output(self, t):
        if t >= self.p["t_fail"] - 1e-12:
            raise ValueError(f"cannot compute at t = {t:g}")
        self.y["y"][0] = 2.0 * self.u["u"][0]

    def initialize(self, t0):
        self.output(t0)

    def step(self, t, h):
        return True


class InitFails(Slave):
    """Refuses its parameters at initialisation (a user mistake found late)."""

    type_name = "test_init_fails"

    def ports(self):
        return [Port("y", "output", 1)]

    def initialize(self, t0):
        raise SlaveError(f"slave {self.name!r}: parameter 'x' must be positive")


class SummaryProbe(Slave):
    """Outputs 1 while the summary.json of ``folder`` says ``running`` (read every step)."""

    type_name = "test_summary_probe"
    parameters = (Param("folder", ""),)

    def ports(self):
        return [Port("running", "output", 1, "1", "1 if summary.json says running")]

    def _read(self):
        import json
        from pathlib import Path

        status = json.loads((Path(self.p["folder"]) / "summary.json").read_text())["status"]
        self.y["running"][0] = 1.0 if status == "running" else 0.0

    def initialize(self, t0):
        self._read()

    def step(self, t, h):
        self._read()
