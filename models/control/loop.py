"""A controller and a FourValveActuator with rigid-load mechanics stepped in a closed loop, sample
by sample, as the co-simulation's controller FMU holds its output between samples: the plain-model
runs behind the Table 6.1 calibration (cosim/experiments.py) and chapter 6's settled mode inputs
(models/optimal/stroke.py).  No physics of its own: the controller (models/control) and the
actuator (models/hydraulics/actuator.py) are the models.
"""
from __future__ import annotations

from typing import Iterator

from models.machines import require_finite, require_positive

__all__ = ["RAMP_TIME", "closed_loop"]

#: the command rises linearly from 0 to v_cmd over this time [s] (the scenarios' start ramps),
#: *assumed*
RAMP_TIME = 0.1


def closed_loop(ctrl, act, v_cmd: float, dt: float, n: int, *, F_ext: float | None = None,
                ramp: float = RAMP_TIME) -> Iterator[tuple[int, object, dict]]:
    """Step ``ctrl`` (a models.control controller) and ``act`` (a FourValveActuator with
    mechanics) ``n`` times by ``dt`` [s]: at each sample the controller reads the actuator's
    outputs and the command ``v_cmd`` [m/s] (ramped in over ``ramp``), the actuator steps with its
    currents and pressure requests and the external force ``F_ext`` [N] (default the machine's
    ``load.F_ext``).  Yields (k, controller output, actuator outputs after the step)."""
    v_cmd = require_finite("v_cmd", v_cmd)
    require_positive("dt", dt)
    require_positive("ramp", ramp)
    F = act.m.load.F_ext if F_ext is None else require_finite("F_ext", F_ext)
    o = act.outputs()
    for k in range(int(n)):
        t = k * dt
        out = ctrl.step(t, dict(v_cmd=v_cmd * min(1.0, t / ramp), p_a=o["p_a"], p_b=o["p_b"], p_s=o["p_s"],
                                p_r=o["p_r"], x=o["x"], v=o["v"]))
        i = out.currents
        o = act.step(dt, dict(i_sa=i[0], i_sb=i[1], i_at=i[2], i_bt=i[3], p_s_cmd=out.p_s_cmd,
                              p_r_cmd=out.p_r_cmd, F_ext=F))
        yield k, out, o
