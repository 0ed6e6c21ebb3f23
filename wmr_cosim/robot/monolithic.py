"""Monolithic reference: the components' equations integrated together, without FMI.

The oracle for co-simulation error. The plant equations are the same pure functions the
plant FMU uses; the controllers are their continuous-time counterparts (the FMUs are their
sampled versions): the integral of eq. (7) as a state, the reference models (8)-(9) as
states, the path law (13) evaluated continuously. The integral's anti-windup clamp becomes,
for a vanishing step, "stay on the limit while saturated and pushing outwards". Integration
uses scipy's DOP853 at tight tolerance, so the co-simulation's deviation from this run is
the coupling (sample-and-hold) error, which shrinks with the communication step.

Supported wiring: the standard one of the paper's scenarios (a ``TricyclePlant``, a
``MotorControl`` and optionally a ``PathController`` connected port-by-name), with sources
on the motor-control inputs; the plant may be the quasi-static ``TricyclePlantQuasiStatic``
and a ``CurrentLimiter`` may sit between the motor control and the plant
(``robot.roles.AMPLIFIER_WIRING``). With both, the amplifier and the plant's currents form an
algebraic loop, solved here exactly at every evaluation of the right-hand side
(:func:`amplifier_loop`: closed form, scipy's brentq where the plant's voltage clamp acts).
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from wmr_components.current_limiter import model as amp_model
from wmr_components.current_limiter.slave import PORTS as AMP_PORTS
from wmr_components.motor_control import model as motor_model
from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
from wmr_components.path_controller import model as path_model
from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_components.tricycle_plant import model as plant_model
from wmr_components.tricycle_plant.slave import PORTS as PLANT_PORTS
from wmr_components.tricycle_plant.slave import QUASI_STATIC_PORTS
from wmr_cosim.engine.results import Result
from wmr_cosim.errors import ScenarioError
from wmr_cosim.robot.roles import paper_roles, port_defaults
from wmr_cosim.scenario import Scenario


def _roles(scenario: Scenario) -> dict[str, str]:
    """Role ("plant", "motor", "path") -> instance name, checking the wiring."""
    roles = paper_roles(scenario, who="monolithic reference")
    if "plant" not in roles or "motor" not in roles:
        raise ScenarioError("monolithic reference: needs a TricyclePlant and a MotorControl")
    return roles


def amplifier_loop(
    command: float,
    emf: float,
    resistance: float,
    limit: float,
    gain: float,
    voltage_limit: float,
) -> tuple[float, float]:
    """The exact solution (u, i) of the amplifier - quasi-static armature loop of one motor.

    ``u = command - gain * excess(i, limit)`` (the CurrentLimiter) and
    ``i = (clip(u, voltage_limit) - emf) / resistance`` (the quasi-static armature).

    Args:
        command: the commanded voltage [V].
        emf: the back-EMF ke * omega [V].
        resistance: the armature resistance [Ohm].
        limit: the current limit [A].
        gain: the amplifier's limiting gain [V/A].
        voltage_limit: the plant's voltage clamp [V].
    """
    free = (motor_model.clip(command, voltage_limit) - emf) / resistance
    if abs(free) <= limit:
        return command, free
    side = 1.0 if free > 0 else -1.0
    current = (command - emf + gain * side * limit) / (resistance + gain)
    u = emf + resistance * current
    if abs(u) <= voltage_limit and abs(command) <= voltage_limit:
        return u, current

    # the clamp acts: u - command + gain * excess((clip(u) - emf) / R) is increasing in u
    def residual(u: float) -> float:
        i = (motor_model.clip(u, voltage_limit) - emf) / resistance
        return u - amp_model.limited_voltage(command, i, limit, gain)

    span = abs(command) + gain * (voltage_limit + abs(emf)) / resistance + limit + 1.0
    u = brentq(residual, -span, span, xtol=1e-14, rtol=4 * np.finfo(float).eps)
    return u, (motor_model.clip(u, voltage_limit) - emf) / resistance


def run_monolithic(scenario: Scenario, rtol: float = 1e-10, atol: float = 1e-12) -> Result:
    """Integrate the scenario's system in one process; columns named like the co-simulation."""
    roles = _roles(scenario)
    inst = {role: scenario.instances[name] for role, name in roles.items()}
    quasi_static = inst["plant"].kind == "TricyclePlantQuasiStatic"
    plant_ports = QUASI_STATIC_PORTS if quasi_static else PLANT_PORTS
    for role, ports in (
        ("plant", plant_ports),
        ("motor", MOTOR_PORTS),
        ("path", PATH_PORTS),
        ("amplifier", AMP_PORTS),
    ):
        if role in inst:
            unknown = sorted(set(inst[role].parameters) - set(port_defaults(ports)))
            if unknown:
                raise ScenarioError(
                    f"monolithic reference: instance {roles[role]!r} has no variable "
                    f"{', '.join(unknown)}"
                )
    pp = {
        **{
            f.name: getattr(plant_model.PlantParameters(), f.name)
            for f in fields(plant_model.PlantParameters)
        },
        **port_defaults(plant_ports),
        **inst["plant"].parameters,
    }
    has_amp = "amplifier" in roles
    ap = {**port_defaults(AMP_PORTS), **(inst["amplifier"].parameters if has_amp else {})}
    mp = {**port_defaults(MOTOR_PORTS), **inst["motor"].parameters}
    has_path = "path" in roles
    cp = {**port_defaults(PATH_PORTS), **(inst["path"].parameters if has_path else {})}
    if int(cp.get("path_type", 0)) != 0:
        raise ScenarioError(
            "monolithic reference: only the straight line (path_type 0) is supported"
        )
    # component features this reference does not model: refuse rather than ignore them
    if int(cp["path_type"]) != 0:
        raise ScenarioError("monolithic reference: only the straight line (path_type 0)")
    plant_sources = [k for k in scenario.sources if k.partition(".")[0] == roles["plant"]]
    if float(pp["load_force"]) != 0.0 or plant_sources:
        raise ScenarioError("monolithic reference: no load_force (or other source) on the plant")
    p = plant_model.PlantParameters(
        **{f.name: float(pp[f.name]) for f in fields(plant_model.PlantParameters)}
    )
    c = plant_model.derived_constants(p)
    gains = (
        path_model.PathGains.triple_pole(cp["k"])
        if int(cp["gain_mode"]) == 0
        else path_model.PathGains(cp["kp"], cp["k1"], cp["k0"])
    )
    src = {
        target.partition(".")[2]: fn
        for target, fn in scenario.sources.items()
        if target.partition(".")[0] == roles["motor"]
    }
    ka, kv, kp = float(mp["ka"]), float(mp["kv"]), float(mp["kp"])
    u_max, steer_mode = float(mp["voltage_limit"]), int(mp["steer_mode"])

    def motor_input(name: str, t: float) -> float:
        return src[name](t) if name in src else float(mp[name])

    def path_outputs(s: list[float]) -> dict[str, float]:
        e_x, e_y, e_th = path_model.line_errors(
            s[0], s[1], s[2], cp["line_x"], cp["line_y"], cp["line_heading"]
        )
        e_y_dot = path_model.cross_track_rate(s[plant_model.IV], e_th)
        alpha_ref = path_model.steering_command(
            e_y,
            e_y_dot,
            s[plant_model.IV],
            gains,
            cp["l"],
            cp["v_min"],
            cp["alpha_max"],
            approach_angle=cp["approach_angle"],
        )
        return {
            "alpha_ref": alpha_ref,
            "v_ref": cp["v_cruise"],
            "e_x": e_x,
            "e_y": e_y,
            "e_theta": e_th,
            "e_y_dot": e_y_dot,
        }

    x0 = plant_model.initial_state(p, pp["x0"], pp["y0"], pp["theta0"], pp["alpha0"], pp["v0"])
    omega_d0, omega_s0 = plant_model.shaft_speeds(x0[3], x0[4], x0[5], p)
    n_plant = len(x0)
    # extra states: integrals of eq. (7) (drive, steer), reference models Omega*_d, Omega*_s, alpha*
    y0 = [*x0, 0.0, 0.0, omega_d0, omega_s0, x0[3]]

    def controller(t: float, s) -> dict[str, float]:
        plant_state = list(s[:n_plant])
        alpha = plant_state[3]
        omega_d, omega_s = plant_model.shaft_speeds(alpha, plant_state[4], plant_state[5], p)
        if has_path:
            po = path_outputs(plant_state)
            alpha_ref, v_ref = po["alpha_ref"], po["v_ref"]
        else:
            alpha_ref, v_ref = motor_input("alpha_ref", t), motor_input("v_ref", t)
        target_d = motor_model.drive_velocity_reference(v_ref, alpha, mp["r"], mp["gear_drive"])
        if steer_mode == 1:
            target_s = motor_input("omega_steer_ref", t)
        else:
            target_s = motor_model.steering_velocity_reference(
                alpha_ref, alpha, kp, mp["gear_steer"]
            )
        i_d, i_s = s[n_plant], s[n_plant + 1]
        u_d = ka * (kv * i_d + omega_d0 - omega_d)
        u_s = ka * (kv * i_s + omega_s0 - omega_s)
        return {
            "alpha_ref": alpha_ref,
            "target_d": target_d,
            "target_s": target_s,
            "omega_d": omega_d,
            "omega_s": omega_s,
            "u_d": u_d,
            "u_s": u_s,
        }

    def voltages(ctl: dict[str, float], plant_state: list[float]) -> dict[str, float]:
        """The plant's voltages (and the amplifier's loop with the currents, if any)."""
        u_d = motor_model.clip(ctl["u_d"], u_max)
        u_s = motor_model.clip(ctl["u_s"], u_max)
        out = {"cmd_d": u_d, "cmd_s": u_s, "u_d": u_d, "u_s": u_s}
        if not has_amp:
            return out
        if not quasi_static:  # the current is a state: no loop
            out["u_d"] = amp_model.limited_voltage(
                u_d, plant_state[plant_model.II_DRIVE], ap["current_limit_drive"], ap["limit_gain"]
            )
            out["u_s"] = amp_model.limited_voltage(
                u_s, plant_state[plant_model.II_STEER], ap["current_limit_steer"], ap["limit_gain"]
            )
            return out
        omega_d, omega_s = plant_model.shaft_speeds(
            plant_state[plant_model.IALPHA],
            plant_state[plant_model.IV],
            plant_state[plant_model.IALPHA_DOT],
            p,
        )
        out["u_d"], _ = amplifier_loop(
            u_d,
            p.torque_constant_drive * omega_d,
            p.resistance_drive,
            ap["current_limit_drive"],
            ap["limit_gain"],
            p.voltage_limit,
        )
        out["u_s"], _ = amplifier_loop(
            u_s,
            p.torque_constant_steer * omega_s,
            p.resistance_steer,
            ap["current_limit_steer"],
            ap["limit_gain"],
            p.voltage_limit,
        )
        return out

    plant_derivatives = (
        plant_model.derivatives_quasi_static if quasi_static else plant_model.derivatives
    )

    def rhs(t: float, s):
        ctl = controller(t, s)
        plant_state = list(s[:n_plant])
        volts = voltages(ctl, plant_state)
        u_d, u_s = volts["u_d"], volts["u_s"]
        dx = plant_derivatives(plant_state, u_d, u_s, p, c)
        alpha, v = plant_state[3], plant_state[4]
        # shaft accelerations, needed by the anti-windup limit
        ca = math.cos(alpha)
        domega_d = (
            mp["gear_drive"] * (dx[4] * ca + v * math.sin(alpha) * dx[3]) / (mp["r"] * ca * ca)
        )
        domega_s = p.gear_steer * dx[5]
        d_int = []
        for u_un, target, omega, domega in (
            (ctl["u_d"], ctl["target_d"], ctl["omega_d"], domega_d),
            (ctl["u_s"], ctl["target_s"], ctl["omega_s"], domega_s),
        ):
            rate = target - omega
            hold = domega / kv  # keeps ka (kv I + Omega0 - Omega) constant
            if u_un >= u_max and rate > hold or u_un <= -u_max and rate < hold:
                rate = hold
            d_int.append(rate)
        alpha_cmd = ctl["alpha_ref"] if steer_mode == 0 else s[n_plant + 4]
        return [
            *dx,
            *d_int,
            kv * (ctl["target_d"] - s[n_plant + 2]),
            kv * (ctl["target_s"] - s[n_plant + 3]),
            kp * (alpha_cmd - s[n_plant + 4]),
        ]

    interval = scenario.record_interval or scenario.base_step
    n_rec = round((scenario.stop_time - scenario.start_time) / interval)
    times = scenario.start_time + np.arange(n_rec + 1) * interval
    sol = solve_ivp(
        rhs,
        (scenario.start_time, scenario.stop_time),
        y0,
        method="DOP853",
        t_eval=times,
        rtol=rtol,
        atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"monolithic reference failed: {sol.message}")

    columns: dict[str, list[float]] = {}
    for k, t in enumerate(sol.t):
        s = sol.y[:, k]
        plant_state = list(s[:n_plant])
        ctl = controller(t, s)
        volts = voltages(ctl, plant_state)
        if quasi_static:
            plant_state = plant_model.with_quasi_static_currents(
                plant_state, volts["u_d"], volts["u_s"], p
            )
        row = {
            f"{roles['plant']}.{n}": val for n, val in plant_model.outputs(plant_state, p).items()
        }
        if has_amp:
            row[f"{roles['amplifier']}.u_drive"] = volts["u_d"]
            row[f"{roles['amplifier']}.u_steer"] = volts["u_s"]
        row.update(
            {
                f"{roles['motor']}.u_drive": volts["cmd_d"],
                f"{roles['motor']}.u_steer": volts["cmd_s"],
                f"{roles['motor']}.omega_drive_model": s[n_plant + 2],
                f"{roles['motor']}.omega_steer_model": s[n_plant + 3],
                f"{roles['motor']}.alpha_model": s[n_plant + 4],
                f"{roles['motor']}.omega_drive_target": ctl["target_d"],
                f"{roles['motor']}.omega_steer_target": ctl["target_s"],
            }
        )
        if has_path:
            row.update(
                {f"{roles['path']}.{n}": val for n, val in path_outputs(plant_state).items()}
            )
        for name, val in row.items():
            columns.setdefault(name, []).append(val)
    dtype = [("time", "f8")] + [(name, "f8") for name in columns]
    data = np.zeros(len(sol.t), dtype=dtype)
    data["time"] = sol.t
    for name, vals in columns.items():
        data[name] = vals
    return Result(data)
