"""Main job of `make demo` (placeholder until the plant FMUs land): machine summary."""
from models.machines import available, load_machine
from models import units


def main() -> int:
    print(f"{'machine':24s} {'A_a mm2':>9s} {'A_b mm2':>9s} {'R':>6s} {'stroke mm':>10s} {'q_max L/h':>10s}")
    for n in available():
        m = load_machine(n)
        c = m.cylinder
        print(f"{n:24s} {units.m2_to_mm2(c.A_a):9.1f} {units.m2_to_mm2(c.A_b):9.1f} {m.R:6.3f} "
              f"{c.stroke * 1e3:10.0f} {units.m3s_to_lph(m.pump.q_max):10.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
