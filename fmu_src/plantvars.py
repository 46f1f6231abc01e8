"""Output variables shared by the plant FMUs (Actuator, FlexibleBeam and the monolithic ActuatorBeam).

(A module without the ``imhyd_`` prefix: it travels inside every FMU's
resources, while another FMU's ``imhyd_`` module does not.)

(name, unit, description); published from FourValveActuator.outputs() /
ActuatorLoadPlant.outputs() under the same names, except the last (t_cav),
which is the sum of the two chambers' cavitation times.
"""

ACTUATOR_OUTPUTS = (
    ("p_a", "Pa", "head chamber pressure (gauge)"),
    ("p_b", "Pa", "rod chamber pressure (gauge)"),
    ("p_s", "Pa", "supply pressure at the valve block (gauge)"),
    ("p_r", "Pa", "return line pressure upstream of the check valve (gauge)"),
    ("F_cyl", "N", "force on the load: p_a A_a - p_b A_b - friction + end stop, + extends"),
    ("K_sa", "m3/(s.Pa0.5)", "actual conductance of valve K_sa"),
    ("K_sb", "m3/(s.Pa0.5)", "actual conductance of valve K_sb"),
    ("K_at", "m3/(s.Pa0.5)", "actual conductance of valve K_at"),
    ("K_bt", "m3/(s.Pa0.5)", "actual conductance of valve K_bt"),
    ("Q_s", "m3/s", "supply flow into the valve block (Q_sa + Q_sb)"),
    ("Q_pump", "m3/s", "pump delivery"),
    ("Q_r", "m3/s", "flow to tank through the back-pressure check"),
    ("P_pump", "W", "pump hydraulic power p_s Q_pump"),
    ("E_pump", "J", "cumulative pump energy"),
    ("E_throttle", "J", "cumulative throttling loss of the four valves"),
    ("t_cav", "s", "cumulative time a chamber spent at the vapour-pressure floor"),
)

#: modal tip deflections exposed by the beam FMUs (extra retained modes stay internal)
N_Q = 3

#: (name, unit, description) of the beam outputs, FlexibleBeam and ActuatorBeam alike
BEAM_OUTPUTS = (
    ("x", "m", "piston position (incl. flexural contribution)"),
    ("v", "m/s", "piston velocity (incl. flexural contribution)"),
    ("theta", "rad", "rigid-body rotation about the hinge"),
    ("omega", "rad/s", "rigid-body angular velocity"),
    ("w_tip", "m", "tip deflection relative to the rigid line"),
) + tuple((f"w_tip_{i + 1}", "m",
           f"tip deflection of flexural mode {i + 1} (phi_{i + 1}(L) q_{i + 1}, mass-normalised mode)")
          for i in range(N_Q))


def publish_actuator_outputs(fmu, o) -> None:
    """Copy the actuator outputs of a models/ outputs dict ``o`` onto the FMU's variables."""
    for n, _, _ in ACTUATOR_OUTPUTS[:-1]:
        setattr(fmu, n, float(o[n]))
    fmu.t_cav = float(o["t_cav_a"] + o["t_cav_b"])
    fmu.cavitation = int(bool(o["cavitation"]))
    fmu.over_rated = int(bool(o["over_rated"]))


def array_publisher(names, extra=()):
    """What :func:`publish_actuator_outputs` does, from the output *array* of a models/ plant whose
    entries are named ``names`` (``FourValveActuator.output_array()``, :data:`OUTPUT_NAMES` of
    models.hydraulics.actuator), compiled once: a function ``(fmu, array)`` that assigns every
    actuator output (and each name of ``extra`` as it is) in straight-line code.  The same values
    as the dict path, bit for bit: the dict holds ``array.tolist()`` too."""
    idx = {n: i for i, n in enumerate(names)}
    body = ["L = a.tolist()"]
    body += [f"f.{n} = L[{idx[n]}]" for n, _, _ in ACTUATOR_OUTPUTS[:-1]]
    body.append(f"f.t_cav = L[{idx['t_cav_a']}] + L[{idx['t_cav_b']}]")
    body += [f"f.{n} = 1 if L[{idx[n]}] else 0" for n in ("cavitation", "over_rated")]  # int(bool(.))
    body += [f"f.{n} = L[{idx[n]}]" for n in extra]
    src = "def publish(f, a):\n" + "".join(f"    {line}\n" for line in body)
    env: dict = {}
    exec(compile(src, "<imhyd publish_actuator_outputs>", "exec"), env)  # noqa: S102 - from the names above
    return env["publish"]


def port_work_var(what: str):
    """The ``W_port`` output of an FMU at one end of a power bond (docs/interfaces.md, "Power
    bonds"; cosim.observers.PowerBondGuard): the work of F_cyl ``what``."""
    from fmu_src.fmubase import Var

    return Var("W_port", "output", "continuous", None, "J",
               f"cumulative work of F_cyl {what}, int F_cyl v dt with its own v: its end of the power bond "
               f"with the FMU it is coupled to, whose W_port is the other (docs/interfaces.md)")
