"""Physics of the tricycle plant (pure functions of ``tricycle_plant.model``, no FMI).

Every check compares the model with an independent statement of the physics: kinematic
formulas, a constrained Newton simulation, an energy balance, a high-accuracy reference
integration. Bounds say where they come from.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson, solve_ivp

from wmr_components.tricycle_plant import model
from wmr_components.tricycle_plant.model import (
    IALPHA,
    IALPHA_DOT,
    IB1,
    IB2,
    IB3,
    ITHETA,
    IV,
    IX,
    IY,
    PlantParameters,
)

P0 = PlantParameters()


def drive_voltage(t: float) -> float:
    """An arbitrary drive voltage [V]: the vehicle moves forward, speeds up and slows down."""
    return 4.0 + 6.0 * math.sin(3.0 * t)


def steer_voltage(t: float) -> float:
    """An arbitrary steering voltage [V]: alpha swings by about +-0.1 rad."""
    return 3.0 * math.cos(5.0 * t)


def run_held(p: PlantParameters, h: float, n: int, pieces: int = 1) -> np.ndarray:
    """Integrate with ``advance`` over n steps h, voltages held per step, from v = 0.1 m/s.

    Each step is advanced in ``pieces`` equal calls (recorded each), so that the record is
    finer than the voltage changes. Returns the states, shape (n * pieces + 1, 11).
    """
    c = model.derived_constants(p)
    state = model.initial_state(p, v0=0.1)
    states = [state]
    for k in range(n):
        t = k * h
        for _ in range(pieces):
            state = model.advance(state, drive_voltage(t), steer_voltage(t), h / pieces, p, c)
            states.append(state)
    return np.array(states)


# --- 1. kinematics -----------------------------------------------------------------------


def test_kinematics_along_a_run_with_varying_voltages():
    """Integrating the kinematic formulas with the recorded v, alpha gives the recorded pose.

    x' = v cos(theta), y' = v sin(theta), theta' = v tan(alpha)/l, alpha' = alpha_dot,
    beta_1,2' = (v -+ omega d)/r with omega = v tan(alpha)/l, beta_3' = v/(r cos(alpha)).
    """
    p, h, n, pieces = P0, 1e-3, 2000, 4
    s = run_held(p, h, n, pieces)
    t = np.arange(n * pieces + 1) * (h / pieces)
    v, alpha, theta = s[:, IV], s[:, IALPHA], s[:, ITHETA]
    omega = v * np.tan(alpha) / p.wheelbase
    # the run must exercise the formulas: moving, turning both ways, steering both ways
    assert v.min() > 0.05 and v.max() > 0.4
    assert alpha.min() < -0.05 and alpha.max() > 0.05
    assert np.ptp(theta) > 0.1

    def integral(rate: np.ndarray) -> np.ndarray:
        return cumulative_simpson(rate, x=t, initial=0.0)

    expected = {
        IX: integral(v * np.cos(theta)),
        IY: integral(v * np.sin(theta)),
        ITHETA: integral(omega),
        IALPHA: integral(s[:, IALPHA_DOT]),
        IB1: integral((v - omega * p.rear_half_track) / p.wheel_radius),
        IB2: integral((v + omega * p.rear_half_track) / p.wheel_radius),
        IB3: integral(v / (p.wheel_radius * np.cos(alpha))),
    }
    for index, value in expected.items():
        error = np.max(np.abs(s[:, index] - s[0, index] - value))
        scale = np.max(np.abs(value))
        # Simpson's rule on the 0.25 ms record: the rates are smooth except where their
        # second or third derivatives jump (voltage changes every 1 ms). Measured 3e-9 of the
        # excursion at most (alpha), 4e-7 on a 1 ms record, 8e-11 on a 0.1 ms record (the
        # error converges: it is quadrature error, not a model error). A wrong formula (e.g.
        # the wrong sign of omega d, a missing 1/cos(alpha)) is off by > 1e-2.
        assert error < 1e-7 * scale, (model.STATE_NAMES[index], error / scale)
    # the pure-model outputs agree with the same formulas
    out = model.outputs(list(s[-1]), p)
    assert out["yaw_rate"] == pytest.approx(omega[-1], rel=1e-14)
    assert out["omega_drive"] == pytest.approx(
        p.gear_drive * v[-1] / (p.wheel_radius * math.cos(alpha[-1])), rel=1e-14
    )


# --- 2. the nonholonomic trap --------------------------------------------------------------

ALPHA_AMPLITUDE, ALPHA_FREQUENCY, V_START = 0.4, 2.0, 0.5


def prescribed_alpha(t: float) -> tuple[float, float, float]:
    """alpha(t) = 0.4 sin(2t) and its first two derivatives."""
    w = ALPHA_FREQUENCY
    return (
        ALPHA_AMPLITUDE * math.sin(w * t),
        ALPHA_AMPLITUDE * w * math.cos(w * t),
        -ALPHA_AMPLITUDE * w * w * math.sin(w * t),
    )


def coasting_parameters(**changes: float) -> PlantParameters:
    """No steering inertia, no wheel-spin or rotor inertia, no friction, no rolling resistance."""
    values = {
        "inertia_front": 0.0,
        "inertia_rotor_steer": 0.0,
        "inertia_wheel_front": 0.0,
        "inertia_wheel_rear": 0.0,
        "inertia_rotor_drive": 0.0,
        "viscous_drive": 0.0,
        "coulomb_drive": 0.0,
        "viscous_steer": 0.0,
        "coulomb_steer": 0.0,
        "rolling_resistance": 0.0,
    }
    values.update(changes)
    return P0.replace(**values)


def coast_kane(p: PlantParameters, t_eval: np.ndarray, naive: bool = False):
    """v(t) from the model's M and C with alpha(t) prescribed and no drive force (Q1 = 0).

    v' = -(C1 + M12 alpha'') / M11. ``naive`` doubles C1: the ordinary Lagrange equations
    applied to the constrained kinetic energy (d/dt(M11 v) = M11 v' + M11' alpha' v).
    """
    c = model.derived_constants(p)

    def rhs(t, y):
        a, ad, add = prescribed_alpha(t)
        m11, m12, _ = model.mass_matrix(a, p, c)
        c1, _ = model.coriolis(a, y[0], ad, p, c)
        return [-((2.0 if naive else 1.0) * c1 + m12 * add) / m11]

    sol = solve_ivp(
        rhs, (0.0, t_eval[-1]), [V_START], t_eval=t_eval, rtol=1e-11, atol=1e-13, method="DOP853"
    )
    assert sol.success
    return sol.y[0]


def coast_newton(m, inertia, a, wheelbase, m_front, t_eval):
    """Independent model: Newton-Euler for (x, y, theta) of R with Lagrange multipliers.

    A planar rigid platform (mass m, yaw inertia ``inertia`` about its centre of mass G at
    distance a ahead of R) carries a point mass m_front at the steering axis F (distance
    l = wheelbase ahead of R). Two no-side-slip constraints A(q, t) q' = 0:
    rear axle  -sin(theta) x' + cos(theta) y' = 0,
    front      velocity of F perpendicular to the wheel direction phi = theta + alpha(t):
               -sin(phi) x' + cos(phi) y' + l cos(alpha) theta' = 0.
    The DAE is index-reduced to [[M, -A^T], [A, 0]] [q'', lambda] = [-h, -A' q'] (no
    reduction to quasi-velocities, no kinetic-energy substitution). Returns v(t) and the
    largest constraint violation.
    """
    l = wheelbase  # noqa: E741 (the paper's symbol)
    total = m + m_front
    s = m * a + m_front * l  # first moment about R
    yaw = inertia + m * a * a + m_front * l * l  # about R

    def rhs(t, y):
        _, _, th, xd, yd, thd = y
        al, ald, _ = prescribed_alpha(t)
        st, ct = math.sin(th), math.cos(th)
        phi = th + al
        sp, cp = math.sin(phi), math.cos(phi)
        mass = np.array([[total, 0.0, -s * st], [0.0, total, s * ct], [-s * st, s * ct, yaw]])
        # velocity-product terms of Newton's equations (centripetal acceleration of G and F)
        hvec = np.array([-s * ct * thd * thd, -s * st * thd * thd, 0.0])
        a_mat = np.array([[-st, ct, 0.0], [-sp, cp, l * math.cos(al)]])
        phid = thd + ald
        a_dot = np.array(
            [[-ct * thd, -st * thd, 0.0], [-cp * phid, -sp * phid, -l * math.sin(al) * ald]]
        )
        qd = np.array([xd, yd, thd])
        kkt = np.zeros((5, 5))
        kkt[:3, :3] = mass
        kkt[:3, 3:] = -a_mat.T
        kkt[3:, :3] = a_mat
        rhs_vec = np.concatenate([-hvec, -a_dot @ qd])
        qdd = np.linalg.solve(kkt, rhs_vec)[:3]
        return [xd, yd, thd, *qdd]

    y0 = [0.0, 0.0, 0.0, V_START, 0.0, 0.0]  # alpha(0) = 0: straight, theta' = 0
    sol = solve_ivp(
        rhs, (0.0, t_eval[-1]), y0, t_eval=t_eval, rtol=1e-11, atol=1e-13, method="DOP853"
    )
    assert sol.success
    x, y, th, xd, yd, thd = sol.y
    v = np.cos(th) * xd + np.sin(th) * yd
    alpha = np.array([prescribed_alpha(t)[0] for t in t_eval])
    rear = -np.sin(th) * xd + np.cos(th) * yd
    front = -np.sin(th + alpha) * xd + np.cos(th + alpha) * yd + l * np.cos(alpha) * thd
    drift = max(np.max(np.abs(rear)), np.max(np.abs(front)))
    return v, drift


T_COAST = np.linspace(0.0, 2.0, 201)


def test_newton_reference_reproduces_the_notes_value():
    """The Newton code itself, cross-checked with the reading notes' number (no front mass)."""
    t = np.array([0.0, 1.0])
    v, drift = coast_newton(22.0, 0.25, 0.05, 0.16, 0.0, t)
    assert drift < 1e-9  # index reduction keeps the constraints (measured 3e-13)
    # notes: v(1 s) = 0.481467 (6 digits); naive Lagrange gives 0.463620
    assert abs(v[1] - 0.481467) < 1e-5


@pytest.mark.parametrize("mass_front", [0.0, 2.5], ids=["no_front_mass", "front_mass_2.5kg"])
def test_coasting_with_prescribed_steering_matches_newton(mass_front):
    """Kane model with alpha(t) imposed: constant energy, no steering torque, = Newton."""
    p = coasting_parameters(mass_front=mass_front)
    c = model.derived_constants(p)
    # the lumped constants are the bare bodies here (otherwise the Newton model differs)
    assert c.m_rear == p.mass_platform and c.m_front == mass_front
    assert c.steer_inertia == 0.0 and c.steer_coupling == 0.0
    v = coast_kane(p, T_COAST)

    # (a) kinetic energy constant: no work is done on a coasting vehicle (DOP853 at rtol 1e-11:
    # measured 1.3e-11; a wrong coupling term changes T by percent)
    energies = []
    torques = []
    for t, vi in zip(T_COAST, v, strict=True):
        a, ad, add = prescribed_alpha(t)
        state = model.initial_state(p, alpha0=a, v0=vi)
        state[IALPHA_DOT] = ad
        energies.append(model.kinetic_energy(state, p, c))
        # (b) steering torque needed: Q2 = C2 + M12 v' + M22 alpha''
        m11, m12, m22 = model.mass_matrix(a, p, c)
        c1, c2 = model.coriolis(a, vi, ad, p, c)
        v_dot = -(c1 + m12 * add) / m11
        torques.append(c2 + m12 * v_dot + m22 * add)
    energies = np.array(energies)
    assert np.max(np.abs(energies / energies[0] - 1.0)) < 1e-9
    # (b) exactly zero with I_f = J_s = 0 (naive Lagrange: -1/2 dM11/dalpha v^2, up to 1.6 N m)
    assert np.max(np.abs(torques)) < 1e-12
    # the speed really changes (yaw energy), so (a) is not trivially true
    assert v.min() < 0.97 * V_START

    # (c) the independent constrained Newton simulation: same v(t)
    v_newton, drift = coast_newton(
        p.mass_platform, p.inertia_platform, p.com_offset, p.wheelbase, mass_front, T_COAST
    )
    assert drift < 1e-9
    # both integrated at rtol 1e-11: measured 7e-12; 1e-6 required (naive: 2e-2, below)
    assert np.max(np.abs(v - v_newton)) < 1e-6

    # the naive Lagrange variant is far off (0.018 m/s at 1 s for no front mass)
    v_naive = coast_kane(p, T_COAST, naive=True)
    assert np.max(np.abs(v_naive - v_newton)) > 1e-2


def test_steering_torque_work_equals_energy_change_with_steering_inertia():
    """With I_f, J_s > 0 the imposed steering needs a torque Q2, and its work is dT.

    T(t) - T(0) = integral(alpha' Q2) dt with Q2 = C2 + M12 v' + M22 alpha'' (no drive
    force). This holds iff u^T C = 1/2 u^T (dM/dt) u, i.e. C is consistent with M (the
    naive Lagrange equations satisfy it too: only the Newton comparison above tells the
    two apart). It checks M and C together with real steering inertia and gear ratio.
    """
    p = coasting_parameters(inertia_front=0.02, inertia_rotor_steer=0.004, gear_steer=3.0)
    c = model.derived_constants(p)

    def rhs(t, y):
        a, ad, add = prescribed_alpha(t)
        m11, m12, m22 = model.mass_matrix(a, p, c)
        c1, c2 = model.coriolis(a, y[0], ad, p, c)
        v_dot = -(c1 + m12 * add) / m11
        q2 = c2 + m12 * v_dot + m22 * add
        return [v_dot, ad * q2]

    sol = solve_ivp(
        rhs, (0.0, 2.0), [V_START, 0.0], t_eval=T_COAST, rtol=1e-11, atol=1e-13, method="DOP853"
    )
    assert sol.success
    energy = []
    for t, vi in zip(T_COAST, sol.y[0], strict=True):
        a, ad, _ = prescribed_alpha(t)
        state = model.initial_state(p, alpha0=a, v0=vi)
        state[IALPHA_DOT] = ad
        energy.append(model.kinetic_energy(state, p, c))
    energy = np.array(energy)
    work = sol.y[1]
    assert np.ptp(work) > 1e-3 * energy[0]  # the torque does real work here
    # integration accuracy rtol 1e-11 of T ~ 3 J
    assert np.max(np.abs(energy - energy[0] - work)) < 1e-9 * energy[0]


# --- 3. energy balance ---------------------------------------------------------------------

POWER_KEYS = ("electrical_in", "copper", "friction", "stop_damper")


def energy_run(p: PlantParameters, u_drive, u_steer, duration: float):
    """solve_ivp of the state augmented with the integrals of the four powers."""
    c = model.derived_constants(p)
    n = len(model.STATE_NAMES)

    def rhs(t, y):
        state = list(y[:n])
        ud, us = u_drive(t), u_steer(t)
        powers = model.power_balance(state, ud, us, p, c)
        return [*model.derivatives(state, ud, us, p, c), *(powers[k] for k in POWER_KEYS)]

    y0 = [*model.initial_state(p), 0.0, 0.0, 0.0, 0.0]
    sol = solve_ivp(rhs, (0.0, duration), y0, method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.success
    state_end = list(sol.y[:n, -1])
    integrals = dict(zip(POWER_KEYS, sol.y[n:, -1], strict=True))
    stored = model.stored_energy(state_end, p, c) - model.stored_energy(list(y0[:n]), p, c)
    return sol, integrals, stored


def test_energy_balance_with_friction_and_rolling_resistance():
    """integral(u i) = Delta(stored) + integral(copper + friction + stop damper)."""
    _, e, stored = energy_run(
        P0, lambda t: 6.0 * math.sin(3.0 * t), lambda t: 3.0 * math.cos(5.0 * t), 2.0
    )
    losses = e["copper"] + e["friction"] + e["stop_damper"]
    # every term matters (a dropped term would break the balance by far more than the bound):
    # measured friction 1.0 %, stored 0.28 % of the input
    assert e["friction"] > 3e-3 * e["electrical_in"]
    assert abs(stored) > 1e-3 * e["electrical_in"]
    # DOP853 at rtol 1e-10 integrates state and energies together: residual measured 3e-15
    # relative (2e-12 with the end stop); a missing or mis-scaled loss term breaks it by
    # > 1e-3 (the smallest term checked above)
    assert abs(e["electrical_in"] - stored - losses) < 1e-8 * e["electrical_in"]


def test_energy_balance_through_the_steering_end_stop():
    """Same balance while a large steering voltage drives alpha into both end stops."""
    sol, e, stored = energy_run(
        P0, lambda t: 3.0 + 2.0 * math.sin(2.0 * t), lambda t: 20.0 * math.sin(4.0 * t), 2.0
    )
    alpha = sol.y[IALPHA]
    # both stops are hit, and the stop damper dissipates a visible share
    assert alpha.max() > P0.steer_limit and alpha.min() < -P0.steer_limit
    assert e["stop_damper"] > 1e-3 * e["electrical_in"]
    losses = e["copper"] + e["friction"] + e["stop_damper"]
    # the stop's contact switches the ODE's right-hand side: DOP853 adapts its steps there
    assert abs(e["electrical_in"] - stored - losses) < 1e-8 * e["electrical_in"]


# --- 4. integrator accuracy ----------------------------------------------------------------


@pytest.mark.parametrize(("h", "n"), [(1e-3, 300), (1e-2, 100), (0.1, 15)])
def test_advance_matches_a_high_accuracy_reference(h, n):
    """``advance`` over communication steps of any length vs DOP853 at rtol 1e-10.

    The reference restarts at every communication point with the same held voltages, so both
    solve the same piecewise-smooth problem.
    """
    p = P0
    c = model.derived_constants(p)
    s_adv = run_held(p, h, n)
    state = list(s_adv[0])
    worst = np.zeros(len(model.STATE_NAMES))
    for k in range(n):
        t = k * h
        ud, us = drive_voltage(t), steer_voltage(t)
        sol = solve_ivp(
            lambda _t, y, ud=ud, us=us: model.derivatives(list(y), ud, us, p, c),
            (0.0, h),
            state,
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        assert sol.success
        state = list(sol.y[:, -1])
        worst = np.maximum(worst, np.abs(np.array(state) - s_adv[k + 1]))
    ref_scale = np.max(np.abs(s_adv), axis=0)
    rel = worst / np.maximum(ref_scale, 1e-3)
    # ETDRK4 substeps h_sub = max_stable_substep = 0.25 / (fastest mechanical rate) = 1.3 ms:
    # the currents' stiff part -(R/L) i is exact, the rest fourth order. What remains is the
    # RK4 quadrature of the mechanical equations over the current's exponential transient
    # after each voltage jump (R/L h_sub = 1.3): ~ (1.3)^5 / 2880 ~ 1e-3 of the torque impulse
    # of that transient, integrated into the speeds and positions. Bounds: currents and rates
    # 1e-4 relative, positions and angles 1e-5 relative (measured: currents < 1e-7, speeds
    # and positions 5e-7 to 4e-6 at every h; the co-simulation's coupling error is ~1e-4).
    for name, r in zip(model.STATE_NAMES, rel, strict=True):
        bound = 1e-4 if name in ("i_drive", "i_steer", "alpha_dot", "v") else 1e-5
        assert r < bound, (name, r)


# --- 5. parameter checks -----------------------------------------------------------------


@pytest.mark.parametrize(
    "changes",
    [
        {"wheelbase": 0.0},
        {"wheelbase": -0.16},
        {"mass_platform": -1.0},
        {"mass_front": -0.1},
        {"com_offset": 0.16},
        {"com_offset": 0.2},
        {"inertia_platform": float("nan")},
        {"wheel_radius": float("nan")},
        {"resistance_drive": float("inf")},
    ],
    ids=lambda ch: ",".join(f"{k}={v}" for k, v in ch.items()),
)
def test_parameter_check_rejects_non_physical_values(changes):
    """check() raises ValueError naming the offending field."""
    p = P0.replace(**changes)
    with pytest.raises(ValueError, match=next(iter(changes))):
        p.check()


def test_parameter_check_accepts_defaults_and_rejects_unknown_names():
    P0.check()
    P0.replace(com_offset=0.0, rolling_resistance=0.0).check()
    with pytest.raises(TypeError):
        P0.replace(wheel_base=0.2)


@pytest.mark.parametrize("h", [1e-7, 5e-6, 1e-5, 2e-4, 2e-3])
def test_etd_step_agrees_with_classical_rk4_where_both_are_accurate(h):
    """Tiny substeps once dropped the -(R/L) i term (the small-z branch of the weights).

    Reference: classical RK4 on the full equations with 100 substeps of h/100, accurate to
    ~(lambda h / 100)^5 there; the ETDRK4 step must agree to its own error, far below the
    size of the -(R/L) i term it would lose (R/L i h = 1000 * 1 A * h).
    """
    p = P0
    c = model.derived_constants(p)
    state = model.initial_state(p, v0=0.167, alpha0=0.1)
    state[model.II_DRIVE], state[model.II_STEER] = 1.0, 0.2
    fine = list(state)
    for _ in range(100):
        fine = model.rk4_step(fine, 3.0, 1.0, h / 100, p, c)
    etd = model.etd_rk4_step(state, 3.0, 1.0, h, p, c)
    lost_term = p.resistance_drive / p.inductance_drive * 1.0 * h
    error = abs(etd[model.II_DRIVE] - fine[model.II_DRIVE])
    assert error < max(1e-6 * lost_term, 1e-13), (h, error, lost_term)


# --- 6. the end-stop contact mode (Model Exchange) ----------------------------------------


def test_contact_mode_gives_the_same_torque_as_the_state_where_they_agree():
    """``stop_torque(..., contact=mode)`` is the co-simulation's ``stop_torque`` wherever the
    mode is the one the state implies, so the ME edition integrates the same equations."""
    p = P0
    for alpha in (-0.7, -0.61, -0.3, 0.0, 0.45, 0.6001, 0.75):
        for alpha_dot in (-2.0, -0.1, 0.0, 0.3, 2.5):
            mode = model.stop_contact(alpha, alpha_dot, p)
            assert mode == (1 if alpha > p.steer_limit else -1 if alpha < -p.steer_limit else 0)
            assert model.stop_torque(alpha, alpha_dot, p, mode) == model.stop_torque(
                alpha, alpha_dot, p
            )


def test_contact_mode_extends_each_side_smoothly_past_the_stop():
    p = P0
    # free mode past the stop: no torque (the event has not been handled yet)
    assert model.stop_torque(0.61, 1.0, p, contact=0) == 0.0
    # contact mode a hair before the stop, moving in: the damper acts, and the spring term is
    # continuous in alpha through the stop (what an event locator needs)
    before = model.stop_torque(p.steer_limit - 1e-9, 1.0, p, contact=1)
    at = model.stop_torque(p.steer_limit, 1.0, p, contact=1)
    assert at == -p.stop_damping * 1.0 and abs(before - at) < 1e-6
    # the lower stop mirrors the upper one, and a stop never pulls
    assert model.stop_torque(-0.62, -0.5, p, -1) == -model.stop_torque(0.62, 0.5, p, 1)
    assert model.stop_torque(0.62, -5.0, p, 1) == 0.0  # rebounding fast: clipped at 0
    # moving into a stop within the tolerance counts as contact, moving out does not
    edge = p.steer_limit - 0.5 * model.CONTACT_TOLERANCE
    assert model.stop_contact(edge, 0.1, p) == 1 and model.stop_contact(edge, -0.1, p) == 0
    assert model.stop_contact(-edge, -0.1, p) == -1
    assert model.stop_event_indicators(0.25, p) == (p.steer_limit - 0.25, 0.25 + p.steer_limit)
