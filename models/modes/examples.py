"""Print the thesis's worked examples (chapters III, IV, VI) next to this package's values.

    python -m models.modes.examples

Columns: item, value printed in the thesis, value computed here, relative residual.
"""
from __future__ import annotations

import sys

from models.machines import load_machine
from models.modes import (
    Mode, alpha_opt, cavitation_load, capability_curve, pcls_chamber_pressures,
    pe_hsre_switch_point, pe_hsre_switch_point_printed, saved_pressure_backpressure,
    throttling_loss_ratio,
)

MPA = 1e6


def rows():
    out = []
    A_a, A_b, p_s, p_r = 7854e-6, 4737e-6, 20 * MPA, 0.7 * MPA
    a = alpha_opt(A_a / A_b)
    for mode, printed, ref in ((Mode.PE, 77e3, "3.2"), (Mode.HSRE, 168e3, "3.3"),
                               (Mode.LSRE, 5900.0, "3.4"), (Mode.PR, 210e3, "3.5 (R/alpha)^2"),
                               (Mode.LSRR, 12.5e3, "3.6 (R/alpha)^2")):
        out.append((f"cavitation load {mode.name} at alpha_opt [N] ({ref})", printed,
                    cavitation_load(mode, a, A_a=A_a, A_b=A_b, p_s=p_s, p_r=p_r)))
    dP = saved_pressure_backpressure(Mode.PE, 1.3, R=1.4, P_m=1.7 * MPA, p_r=0.0, P_0=0.7 * MPA)
    out.append(("PCLS example dP_s [MPa] (4.31)", 0.55, dP / MPA))
    pb = pcls_chamber_pressures(Mode.PE, 1.3, F=0.0, A_a=1.4e-3, A_b=1e-3, p_r=0.0, P_m=1.7 * MPA)[2]
    out.append(("PCLS example ratio dP_s / p_b,PCLS (4.32, our reading)", 0.37, dP / pb))
    out.append(("throttling loss ratio at alpha_opt, R = 1.658 (4.5)", 2.1, throttling_loss_ratio(alpha_opt(1.658), 1.658)))
    ext = load_machine("telehandler_extender")
    f, v = capability_curve(Mode.PE, ext, 80, F_min=0.0)
    out.append(("extender PE max force [kN] (6.3)", 97.0, f.max() / 1e3))
    out.append(("extender PE max speed [m/s] (6.3)", 0.4, v.max()))
    f, v = capability_curve(Mode.HSRE, ext, 80, F_min=0.0)
    out.append(("extender HSRE max force [kN] (6.3)", 50.3, f.max() / 1e3))
    out.append(("extender HSRE max speed [m/s] (6.3)", 0.8, v.max()))
    f, v = capability_curve(Mode.LSRE, ext, 80)
    out.append(("extender LSRE max force [kN] (6.3.4)", 1.4, f.max() / 1e3))
    F, vs = pe_hsre_switch_point(ext)
    out.append(("PE/HSRE switch load [kN], numerical intersection", float("nan"), F / 1e3))
    out.append(("PE/HSRE switch speed [m/s], numerical intersection", float("nan"), vs))
    out.append(("eq 6.43 as printed [kN] (above HSRE limit)", float("nan"),
                pe_hsre_switch_point_printed(ext.R, p_s=ext.pump.p_max, A_b=ext.cylinder.A_b) / 1e3))
    return out


def main() -> int:
    for name, printed, ours in rows():
        res = (ours / printed - 1.0) if printed == printed else float("nan")
        print(f"{name:62s} {printed:12.5g} {ours:12.5g} {res:+9.2%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
