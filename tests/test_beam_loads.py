"""FlexibleBeamLoad, RigidMass and the linkage (eq. 7.5-7.7, 7.18)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from models.beam import (BeamParameters, ConstantArmLinkage, FlexibleBeamLoad, FlexibleBeamParameters,
                         PinLinkage, RigidMass, RigidMassParameters)
from models.machines import ParameterError, load_machine

BEAM = BeamParameters(7.0, 2.5e6, 150.0, tip_mass=800.0, tip_inertia=60.0)
LINK = PinLinkage(base_x=0.9, base_y=-0.7, L_a=2.0, h_a=0.0, l_min=1.2, stroke=0.845, beam_length=7.0)


def _beam(n_modes=3, zeta=0.0, gravity=0.0, link=LINK, **kw):
    return FlexibleBeamLoad(FlexibleBeamParameters(BEAM, n_modes=n_modes, zeta=(zeta,), gravity=gravity, **kw),
                            link, x0=0.3)


def _excite(b, q0=(0.02, -0.005, 0.002), omega0=0.05):
    y = b.get_state()  # (theta, q_1..q_n, omega, qd_1..qd_n, t): the state, time last
    y[1:1 + b.n] = q0[:b.n]
    y[1 + b.n] = omega0
    b.set_state(y)


@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_energy_constant_in_free_vibration(gravity):
    b = _beam(gravity=gravity)
    _excite(b)
    E0 = b.energy()
    Es = []
    for _ in range(10000):  # 10 s at dt = 1 ms
        b.step(1e-3, 0.0, 0.0)
        Es.append(b.energy())
    ref = E0 if gravity == 0.0 else 0.5 * b.modal.J * 0.05**2 + 0.5 * sum(
        (w * q) ** 2 for w, q in zip(b.modal.omega, (0.02, -0.005, 0.002)))  # kinetic+elastic scale
    assert np.max(np.abs(np.array(Es) - E0)) < 1e-3 * abs(ref)
    assert abs(b.tip_deflection) > 0.0


def test_free_flexural_vibration_matches_closed_form():
    # no gravity, no force: theta = theta0 + omega0 t, q_i = q_i0 cos(w_i t) exactly
    b = _beam(n_modes=2)
    _excite(b, q0=(0.02, -0.004))
    th0 = b.theta
    for _ in range(2000):
        b.step(1e-3, 0.0, 0.0)
    t = 2.0
    assert b.theta == pytest.approx(th0 + 0.05 * t, abs=1e-12)
    # RK4 phase error at h*omega = 0.1 over 2 s: ~1e-4 rad on mode 2 -> tolerance 1e-3 of amplitude
    np.testing.assert_allclose(b.q, np.array([0.02, -0.004]) * np.cos(b.modal.omega * t), atol=2e-5)


def test_modal_damping_decay_rate():
    b = _beam(n_modes=1, zeta=0.05)
    _excite(b, q0=(0.02,), omega0=0.0)
    w = b.modal.omega[0]
    wd = w * math.sqrt(1 - 0.05**2)
    for _ in range(1500):
        b.step(1e-3, 0.0, 0.0)
    t = 1.5
    exact = 0.02 * math.exp(-0.05 * w * t) * (math.cos(wd * t) + 0.05 * w / wd * math.sin(wd * t))
    assert b.q[0] == pytest.approx(exact, abs=1e-7)


@pytest.mark.parametrize("at_tip", [False, True])
def test_power_balance_cylinder_work_equals_energy_gain(at_tip):
    """E(t) - E(0) = int F v dt - work of the external load (gravity inside E)."""
    b = _beam(n_modes=2, gravity=9.81, zeta=0.0, external_at_tip=at_tip)
    F, M_ext, dt = 1.2e5, 3.0e4, 1e-4
    phi_L = b.modal.shape_at(7.0)

    def load_rate():  # rate of work of the external moment (resisting)
        r = b.omega
        if at_tip:
            r += float(phi_L @ b.q_dot) / 7.0   # tip force M/L moves with d(L theta + w(L))/dt
        return M_ext * r

    E0, W, W_F = b.energy(), 0.0, 0.0
    p_prev, pf_prev = F * b.v - load_rate(), F * b.v
    for _ in range(3000):
        b.step(dt, F, M_ext)
        p, pf = F * b.v - load_rate(), F * b.v
        W += 0.5 * (p + p_prev) * dt
        W_F += 0.5 * (pf + pf_prev) * dt
        p_prev, pf_prev = p, pf
    assert b.energy() - E0 == pytest.approx(W, rel=1e-5)
    assert abs(W) > 100.0
    # the beam's port work (F times the piston's displacement, eq. 7.18) is the same int F v dt
    # as this quadrature of the piston speed
    assert b.W_port == pytest.approx(W_F, rel=1e-6) and abs(W_F) > 1e3


def test_rigid_beam_constant_arm_closed_form():
    link = ConstantArmLinkage(L_a=2.0, cos_gamma=0.8, beam_length=7.0)
    b = FlexibleBeamLoad(FlexibleBeamParameters(BEAM, n_modes=0, gravity=0.0), link, x0=0.1)
    F = 5.0e4
    for _ in range(500):
        b.step(1e-3, F, 0.0)
    a = F * 1.6 / b.modal.J
    assert b.omega == pytest.approx(a * 0.5, rel=1e-12)
    assert b.x == pytest.approx(0.1 + 1.6 * 0.5 * a * 0.25, rel=1e-10)
    assert b.v == pytest.approx(1.6 * a * 0.5, rel=1e-12)


def test_state_save_restore_reproduces_trajectory():
    b = _beam(n_modes=2, zeta=0.02, gravity=9.81)
    for _ in range(50):
        b.step(1e-3, 9e4, 0.0)
    s = b.get_state()
    s_copy = s.copy()
    for _ in range(50):
        b.step(1e-3, 9e4, 1e3)
    out1 = (b.x, b.v, b.theta, b.tip_deflection)
    s[:] = 0.0  # the saved state is a copy: mutating it must not matter
    b.set_state(s_copy)
    for _ in range(50):
        b.step(1e-3, 9e4, 1e3)
    assert (b.x, b.v, b.theta, b.tip_deflection) == out1
    with pytest.raises(ParameterError):
        b.set_state(np.zeros(3))


def test_pure_derivatives_do_not_touch_state():
    b = _beam(n_modes=2, gravity=9.81)
    s = b.get_state()
    y = s[:-2] + 0.01  # (y, W_port, t)
    d1 = b.derivatives(0.0, y, 1e5, 0.0)
    assert np.array_equal(b.get_state(), s)
    assert np.array_equal(d1, b.derivatives(3.0, y, 1e5, 0.0))


def test_rigid_mass_matches_closed_form_and_interface():
    rm = RigidMass(RigidMassParameters(mass=500.0, F_const=2000.0), x0=0.05, v0=0.1)
    for _ in range(1000):
        rm.step(1e-3, 5000.0, 1000.0)
    a = (5000.0 - 2000.0 - 1000.0) / 500.0
    assert rm.v == pytest.approx(0.1 + a, rel=1e-12)
    assert rm.x == pytest.approx(0.05 + 0.1 + 0.5 * a, rel=1e-12)
    s = rm.get_state()
    rm.step(1e-3, 0.0, 0.0)
    rm.set_state(s)
    assert rm.t == pytest.approx(1.0) and rm.x == pytest.approx(0.05 + 0.1 + 0.5 * a, rel=1e-12)
    np.testing.assert_allclose(rm.derivatives(0.0, np.array([0.0, 2.0]), 5000.0, 1000.0), [2.0, a])
    m = load_machine("backhoe_crowd")
    assert RigidMass.from_machine(m).params.mass == m.load.mass
    with pytest.raises(ParameterError, match="rigid_mass.mass"):
        RigidMassParameters(mass=0.0)


@settings(max_examples=25)
@given(x=st.floats(0.0, 0.845), h_a=st.floats(-0.2, 0.2))
def test_linkage_kinematics_over_the_whole_range(x, h_a):
    link = PinLinkage(0.9, -0.7, 2.0, h_a, 1.2 + 0.05 * abs(h_a), 0.845, 7.0)
    th = link.theta_of_x(x)
    xx, arm, c = link.jacobian(th, 0.0)
    assert xx == pytest.approx(x, abs=1e-9)
    eps = 1e-6
    fd = (link.length(th + eps) - link.length(th - eps)) / (2 * eps)
    assert arm == pytest.approx(fd, rel=1e-6)           # moment arm = dl/dtheta
    assert arm > 0
    if h_a == 0.0:
        assert arm == pytest.approx(2.0 * c, rel=1e-12)  # L_a cos(gamma), eq. 7.7
    # flexural part: moving the rod eye by w along the normal changes x by ~cos(gamma) w
    w = 1e-4
    ct, st_ = math.cos(th), math.sin(th)
    A = np.array([2.0 * ct - (h_a + w) * st_, 2.0 * st_ + (h_a + w) * ct])
    l_w = np.hypot(*(A - [0.9, -0.7]))
    assert link.jacobian(th, w)[0] == pytest.approx(l_w - link.l_min, abs=1e-8)
    # dx/dtheta with deflection equals the finite-difference derivative of x(theta, w)
    fdw = (link.jacobian(th + eps, w)[0] - link.jacobian(th - eps, w)[0]) / (2 * eps)
    assert link.jacobian(th, w)[1] == pytest.approx(fdw, rel=1e-6)


def test_bad_geometry_raises_naming_the_parameter():
    with pytest.raises(ParameterError, match=r"linkage.L_a = 7.5"):
        PinLinkage(0.9, -0.7, 7.5, 0.0, 1.2, 0.845, 7.0)
    with pytest.raises(ParameterError, match=r"linkage.l_min = 0.5"):
        PinLinkage(0.9, -0.7, 2.0, 0.0, 0.5, 0.845, 7.0)      # shorter than |r_A - r_B|
    with pytest.raises(ParameterError, match=r"linkage.stroke = 2.5"):
        PinLinkage(0.9, -0.7, 2.0, 0.0, 1.2, 2.5, 7.0)        # longer than r_A + r_B
    with pytest.raises(ParameterError, match="linkage.L_a"):
        ConstantArmLinkage(L_a=8.0, cos_gamma=0.9, beam_length=7.0)
    with pytest.raises(ParameterError, match="base pivot"):
        PinLinkage(0.0, 0.0, 2.0, 0.0, 1.2, 0.845, 7.0)
    with pytest.raises(ParameterError, match="beam_length"):
        FlexibleBeamLoad(FlexibleBeamParameters(BEAM, n_modes=1),
                         PinLinkage(0.9, -0.7, 2.0, 0.0, 1.2, 0.845, 6.0))
    with pytest.raises(ParameterError, match="F_cyl"):
        _beam(n_modes=1).step(1e-3, float("nan"))


def test_telehandler_boom_from_machine_file():
    b = FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"))
    f = b.modal.omega / (2 * math.pi)
    assert 2.0 < f[0] < 8.0 and b.n == 2           # "a few Hz" boom bounce
    lo, hi = b.linkage.theta_range
    assert math.degrees(hi - lo) > 30.0
    # the holding force near horizontal is a plausible boom-cylinder load (p_a < 25 MPa)
    m = load_machine("telehandler_boom")
    F_hold = b.params.gravity * b.modal.S1 * math.cos(0.0) / b.linkage.moment_arm(0.0)
    assert F_hold / m.cylinder.A_a < 25e6


def test_modal_tip_deflections_sum_to_tip_deflection():
    b = FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"), x0=0.3, n_modes=3)
    for _ in range(200):
        b.step(1e-3, 2.0e5, 0.0)
    w = b.modal_tip_deflections
    assert len(w) == 3 and abs(w[0]) > 1e-6
    assert float(np.sum(w)) == pytest.approx(b.tip_deflection, rel=1e-12, abs=1e-15)


# ------------------------------------------------------------------ static hold
def _potential_gradient(b, y, F, M_ext, h=1e-7):
    """d/d(theta, q) of Pi = V(theta, q) - F x(theta, q) + (work of M_ext), by central differences.

    Independent of ``derivatives``: only the energy (V, eq. 7.5-7.7's potential) and the
    linkage output x (eq. 7.18) enter; at a static equilibrium under the constant
    cylinder force F every component vanishes (principle of stationary potential).
    """
    n = b.n
    L = b.params.beam.length
    phi_L = b.modal.shape_at(L) if n else np.zeros(0)

    def Pi(z):
        yy = np.zeros_like(y)
        yy[:n + 1] = z
        ext_disp = z[0] + (float(phi_L @ z[1:]) / L if (b.params.external_at_tip and n) else 0.0)
        return b.energy(yy) - F * b.outputs(yy)[0] + M_ext * ext_disp

    z0 = y[:n + 1].copy()
    g = np.empty(n + 1)
    for i in range(n + 1):
        e = np.zeros(n + 1)
        e[i] = h
        g[i] = (Pi(z0 + e) - Pi(z0 - e)) / (2 * h)
    return g


@settings(max_examples=12)
@given(x0=st.floats(0.02, 0.82), M_ext=st.floats(-2.0e4, 6.0e4), n_modes=st.integers(0, 3),
       at_tip=st.booleans())
def test_static_hold_is_an_equilibrium_with_the_piston_at_x0(x0, M_ext, n_modes, at_tip):
    m = load_machine("telehandler_boom")
    b = FlexibleBeamLoad.from_machine(m, x0=0.1, n_modes=n_modes, external_at_tip=at_tip)
    y, F = b.static_hold(x0, M_ext)
    n = b.n
    assert y.shape == (2 * n + 2,) and np.all(y[n + 1:] == 0.0)  # at rest
    assert b.outputs(y)[0] == pytest.approx(x0, abs=1e-11)    # piston exactly at x0 (deflected)
    assert b.outputs(y)[1] == 0.0
    # residual of the equations of motion: all accelerations vanish
    d = b.derivatives(0.0, y, F, M_ext)
    F_scale = abs(F) * b.linkage.moment_arm(y[0]) + abs(M_ext) + b.params.gravity * b.modal.S1
    assert abs(d[n + 1]) * b.modal.J < 1e-9 * F_scale   # moment residual [N m]
    if n:
        assert np.abs(d[n + 2:]).max() < 1e-9 * np.abs(b.modal.omega**2 * y[1:n + 1]).max()
    # independent check: stationary total potential (finite differences of energy and x only)
    g = _potential_gradient(b, y, F, M_ext)
    assert abs(g[0]) < 1e-5 * F_scale
    if n:
        assert np.abs(g[1:]).max() < 1e-5 * F_scale
    # the boom sags under gravity (tip below the rigid line)
    if n and M_ext >= 0.0:
        assert float(b.modal.shape_at(b.params.beam.length) @ y[1:n + 1]) < 0.0
    # rigid estimate of the holding force is within the (small) flexural correction
    F_rigid = (b.params.gravity * b.modal.S1 * math.cos(y[0]) + M_ext) / b.linkage.moment_arm(y[0])
    assert F == pytest.approx(F_rigid, rel=0.05)


def test_beam_at_hold_with_its_force_stays_still():
    m = load_machine("telehandler_boom")
    b = FlexibleBeamLoad.from_machine(m, x0=0.1, n_modes=2)
    F = b.reset_hold(0.25, 3.0e3)
    x0, w0 = b.x, b.tip_deflection
    assert x0 == pytest.approx(0.25, abs=1e-11) and w0 < -1e-3
    for _ in range(1000):
        b.step(1e-3, F, 3.0e3)
    assert abs(b.tip_deflection - w0) < 1e-9 and abs(b.x - x0) < 1e-9 and abs(b.v) < 1e-9
    # the undeformed start at the rigid angle (the old FMU start) rings instead
    u = FlexibleBeamLoad.from_machine(m, x0=0.25, n_modes=2)
    for _ in range(300):
        u.step(1e-3, F, 3.0e3)
    assert abs(u.tip_deflection) > 1e-3


def test_rigid_mass_static_hold():
    r = RigidMass(RigidMassParameters(500.0, F_const=1.2e3), x0=0.0)
    y, F = r.static_hold(0.3, 800.0)
    assert F == 2.0e3 and list(y) == [0.3, 0.0]
    assert np.all(r.derivatives(0.0, y, F, 800.0) == 0.0)
    assert r.reset_hold(0.3, 800.0) == 2.0e3 and r.x == 0.3
    r.step(1.0, F, 800.0)
    assert r.x == 0.3 and r.v == 0.0
    with pytest.raises(ParameterError, match="external"):
        r.static_hold(0.3, float("nan"))


def test_static_hold_bad_position_raises():
    b = FlexibleBeamLoad.from_machine(load_machine("telehandler_boom"), n_modes=1)
    with pytest.raises(ParameterError, match="x0"):
        b.static_hold(float("nan"))
    with pytest.raises(ParameterError, match="out of reach"):
        b.static_hold(50.0)


def test_rigid_mass_step_with_interface_sensitivities_against_expm():
    """RigidMass.step with dF_dx, dF_dv (co-simulation interface Jacobian): the closed form of
    M e'' = F - F_load + k e + c e' from rest against scipy's matrix exponential, over springs from
    weak to stiff and damping from none to heavy (hypothesis-free grid, seeded)."""
    import numpy as np
    from scipy.linalg import expm

    from models.beam import RigidMass, RigidMassParameters

    rng = np.random.default_rng(7)
    for _ in range(400):
        mass = 10 ** rng.uniform(1, 4)
        k = -(10 ** rng.uniform(0, 10)) if rng.random() > 0.1 else 0.0
        c = -(10 ** rng.uniform(0, 6)) if rng.random() > 0.1 else 0.0
        F, dt, v0 = rng.normal() * 1e4, 10 ** rng.uniform(-4, -1.5), rng.normal()
        rm = RigidMass(RigidMassParameters(mass, 0.0), x0=0.3, v0=v0)
        rm.step(dt, F, 0.0, k, c)
        A = np.array([[0, 1, 0], [k / mass, c / mass, F / mass], [0, 0, 0]])
        e, de, _ = expm(A * dt) @ [0.0, 0.0, 1.0]
        scale = abs(F) / mass * dt * dt + 1e-300
        assert abs(rm.x - (0.3 + v0 * dt + e)) < 1e-6 * scale + 1e-15
        assert abs(rm.v - (v0 + de)) < 1e-6 * abs(F) / mass * dt + 1e-15
    # without sensitivities: the constant-acceleration step, unchanged
    rm = RigidMass(RigidMassParameters(100.0, 0.0), x0=0.0, v0=1.0)
    rm.step(0.1, 50.0)
    assert rm.x == 0.1 + 0.5 * 0.5 * 0.01 and rm.v == 1.05


@settings(max_examples=60, deadline=None)
@given(F=st.floats(-5e4, 5e4), dF_dt=st.floats(-1e6, 1e6), k=st.sampled_from([0.0, -1e4, -1e7]),
       c=st.sampled_from([0.0, -1e3]), ext=st.floats(-2e4, 2e4), v0=st.floats(-0.5, 0.5))
def test_rigid_mass_port_work_is_the_integral_of_force_times_speed(F, dF_dt, k, c, ext, v0):
    """RigidMass.W_port (the work-energy theorem of eq. 5.18) against an independent quadrature of
    F(s) v(s) over the step, F(s) = F + dF_dt (s - h/2) + k e + c e' on the motion integrated by
    scipy's solve_ivp (the step's interface terms: ramp, stiffness, damping)."""
    from scipy.integrate import solve_ivp

    mass, F_const, h = 500.0, 1.5e3, 0.004
    rm = RigidMass(RigidMassParameters(mass, F_const), x0=0.2, v0=v0)
    rm.step(h, F, ext, dF_dx=k, dF_dv=c, dF_dt=dF_dt)

    def rhs(s, y):  # y = (x, v, W): e = x - x0 - v0 s
        e, de = y[0] - 0.2 - v0 * s, y[1] - v0
        Fs = F + dF_dt * (s - 0.5 * h) + k * e + c * de
        return [y[1], (Fs - F_const - ext) / mass, Fs * y[1]]

    sol = solve_ivp(rhs, (0.0, h), [0.2, v0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14)
    x1, v1, W = sol.y[:, -1]
    assert rm.x == pytest.approx(x1, rel=1e-9, abs=1e-12) and rm.v == pytest.approx(v1, rel=1e-9, abs=1e-11)
    scale = (abs(F) + abs(dF_dt) * h + F_const + abs(ext)) * (abs(v0) * h + abs(x1 - 0.2)) + 1e-9
    assert abs(rm.W_port - W) < 1e-7 * scale


def test_both_loads_follow_one_protocol():
    """RigidMass and FlexibleBeamLoad implement models.beam.PistonLoad: the same methods, the
    saved state with time last (as the actuator's), the same step signature; the beam refuses
    interface terms it cannot use, naming them."""
    from models.beam import PistonLoad

    m = load_machine("telehandler_boom")
    rm, b = RigidMass.from_machine(m, x0=0.3), FlexibleBeamLoad.from_machine(m, x0=0.3)
    for load in (rm, b):
        assert isinstance(load, PistonLoad)
        y, F = load.static_hold(0.3, 0.0)
        assert load.outputs(y) == pytest.approx((0.3, 0.0), abs=1e-12)
        assert len(load.state_names) == len(y) == len(load.atol) == len(load.fd_scale)
        load.reset_hold(0.3, 0.0)
        load.step(1e-3, F, 0.0, dF_dx=0.0, dF_dv=0.0, dF_dt=0.0)
        s = load.get_state()
        assert s[-1] == pytest.approx(1e-3) and len(s) == len(y) + 2  # the port work, time last
        assert s[-2] == load.W_port
        assert load.energy() == pytest.approx(load.energy(s[:-2]))
        P_damp, P_ext = load.power(s[:-2], 100.0)
        assert P_damp >= 0.0 and P_ext == pytest.approx(100.0 * (load.v if load.kind == "rigid" else s[:-2][b.n + 1]))
    assert rm.default_external(m) == m.load.F_ext and b.default_external(m) == 0.0
    assert RigidMass.from_machine(m).params.F_const == 0.0  # the machine's F_ext is the external input
    with pytest.raises(ParameterError, match="dF_dt must be 0"):
        b.step(1e-3, 1e4, 0.0, dF_dt=5.0)
