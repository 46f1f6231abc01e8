"""DutyCycle FMU: operator command v_cmd and external load over time from a table.

No equations here: the table handling is models.dutycycle.DutyCycle.
"""
from fmu_src.fmubase import ModelFmu, Var
from models.dutycycle import DutyCycle as _Table

DEFAULT_TABLE = "0 0 0 0; 1 0 0 0; 1.5 0.1 2000 0; 4 0.1 2000 0; 4.5 -0.1 -1000 0; 8 -0.1 -1000 0; 8.5 0 0 0"


class DutyCycle(ModelFmu):
    description = ("Operator and environment: commanded piston velocity v_cmd and external "
                   "load (force F_ext, moment M_ext) over time, linear between the rows of "
                   "the table parameter, held before the first and after the last row")
    variables = (
        Var("table", "parameter", "fixed", DEFAULT_TABLE, None,
            "breakpoints 't v_cmd F_ext [M_ext]' in s, m/s, N, N.m; rows separated by ';'"),
        Var("v_cmd", "output", "continuous", None, "m/s", "commanded piston velocity (operator joystick)"),
        Var("F_ext", "output", "continuous", None, "N", "external force on the load"),
        Var("M_ext", "output", "continuous", None, "N.m", "external moment on the load"),
    )

    def build(self):
        self.model = _Table.from_text(self.table, "table")
        self.v_cmd, self.F_ext, self.M_ext = self.model.at(self.start_time)

    def step(self, t, dt):
        self.v_cmd, self.F_ext, self.M_ext = self.model.at(t + dt)
