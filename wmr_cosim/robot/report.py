"""Everything robot-specific the master itself does not know: reference curves, metrics, plots.

The master runs any FMUs; this module reads the results of the paper's scenarios
(instances of ``TricyclePlant``, ``MotorControl``, ``PathController``) to draw the paper-style
figures and to compute the summary printed by ``wmr-cosim run``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from wmr_components.path_controller import model as path_model
from wmr_components.path_controller import paths as path_paths
from wmr_components.path_controller import tracking as path_tracking
from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_components.tricycle_plant.slave import PORTS as PLANT_PORTS
from wmr_cosim.engine.results import Result
from wmr_cosim.robot.roles import loop_roles
from wmr_cosim.scenario import Scenario


def _role(scenario: Scenario, role: str) -> str | None:
    """The instance playing ``role`` (:func:`~wmr_cosim.robot.roles.loop_roles`), if any."""
    name = getattr(loop_roles(scenario), role)
    return name if name in scenario.instances else None


def _param(scenario: Scenario, instance: str, ports, name: str) -> float:
    default = {p.name: p.start for p in ports}[name]
    return float(scenario.instances[instance].parameters.get(name, default))


def cross_track_reference(result: Result, scenario: Scenario) -> np.ndarray | None:
    """e_y,ref(t): the triple-pole solution of eq. (12) from the run's own start.

    The start (e_y0, e_y'0, e_y''0) is read from the run at t0: e_y'0 = v sin(e_theta) and
    e_y''0 = v^2 cos(e_theta) tan(alpha) / l. Returns None unless the path controller runs
    with triple-pole gains (gain_mode 0); eq. (12) is that controller's promise, not a
    swapped-in one's.
    """
    path = _role(scenario, "path")
    plant = _role(scenario, "plant")
    if path is None or plant is None or scenario.instances[path].kind != "PathController":
        return None
    if int(_param(scenario, path, PATH_PORTS, "gain_mode")) != 0:
        return None
    if int(_param(scenario, path, PATH_PORTS, "path_type")) != 0:
        return None  # eq. (12) from the start holds on the straight line only
    k = _param(scenario, path, PATH_PORTS, "k")
    wheelbase = _param(scenario, plant, PLANT_PORTS, "wheelbase")
    e_y0 = float(result[f"{path}.e_y"][0])
    e_theta0 = float(result[f"{path}.e_theta"][0])
    v0 = float(result[f"{plant}.v"][0])
    alpha0 = float(result[f"{plant}.alpha"][0])
    e_y_dot0 = v0 * math.sin(e_theta0)
    e_y_ddot0 = v0 * v0 * math.cos(e_theta0) * math.tan(alpha0) / wheelbase
    t = result["time"] - result["time"][0]
    return np.array([path_model.triple_pole_solution(ti, k, e_y0, e_y_dot0, e_y_ddot0) for ti in t])


def reference_path(scenario: Scenario, instance: str) -> path_paths.Path | None:
    """The path an instance of PathController, PurePursuit or Stanley follows, or None.

    Read from the instance's parameters (the three FMUs describe paths alike).

    Args:
        scenario: the scenario.
        instance: the path controller's instance name.
    """
    inst = scenario.instances.get(instance)
    if inst is None or inst.kind not in ("PathController", "PurePursuit", "Stanley"):
        return None
    defaults = {p.name: p.start for p in PATH_PORTS if p.causality == "parameter"}
    values = {**defaults, **inst.parameters}
    names = [n for n in path_tracking.PATH_PARAMETER_NAMES if n != "path_type"]
    try:
        return path_paths.make_path(int(values["path_type"]), **{n: values[n] for n in names})
    except (ValueError, TypeError):
        return None


def summary(result: Result, scenario: Scenario) -> dict[str, float]:
    """Key numbers of a run (SI units): final errors, peaks, deviation from eq. (12)."""
    out: dict[str, float] = {}
    path = _role(scenario, "path")
    plant = _role(scenario, "plant")
    motor = _role(scenario, "motor")
    names = set(result.names)
    if path is not None:
        # e_x is the along-track coordinate of eq. (4) (how far along the path), not an error
        for e, key in (
            ("e_x", "final_along_track_position"),
            ("e_y", "final_e_y"),
            ("e_theta", "final_e_theta"),
        ):
            if f"{path}.{e}" in names:
                out[key] = float(result[f"{path}.{e}"][-1])
        ref = cross_track_reference(result, scenario) if f"{path}.e_y" in names else None
        if ref is not None:
            out["max_abs_e_y_minus_eq12"] = float(np.max(np.abs(result[f"{path}.e_y"] - ref)))
    if plant is not None and f"{plant}.alpha" in names:
        out["peak_abs_alpha"] = float(np.max(np.abs(result[f"{plant}.alpha"])))
    if motor is not None and plant is not None and f"{motor}.omega_steer_model" in names:
        diff = result[f"{plant}.omega_steer"] - result[f"{motor}.omega_steer_model"]
        out["max_abs_omega_steer_minus_eq8"] = float(np.max(np.abs(diff)))
    return out


def _vehicle_outline(
    x: float, y: float, theta: float, alpha: float, wheelbase: float, d: float, r: float
):
    """Line segments of the tricycle seen from above (rear axle, body, front wheel)."""
    c, s = math.cos(theta), math.sin(theta)
    front = (x + wheelbase * c, y + wheelbase * s)
    rear_l = (x - d * s, y + d * c)
    rear_r = (x + d * s, y - d * c)
    cw, sw = math.cos(theta + alpha), math.sin(theta + alpha)
    wheel = ((front[0] - r * cw, front[1] - r * sw), (front[0] + r * cw, front[1] + r * sw))
    return [(rear_l, rear_r), ((x, y), front), (rear_l, front), (rear_r, front), wheel]


def plot(result: Result, scenario: Scenario, out_dir: Path) -> list[Path]:
    """Draw the scenario's plots (``[plots] kinds``) as PNG files; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    path = _role(scenario, "path")
    plant = _role(scenario, "plant")
    motor = _role(scenario, "motor")
    t = result["time"]
    written = []
    for kind in scenario.plots:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        if kind == "trajectory" and plant:
            x, y = result[f"{plant}.x"], result[f"{plant}.y"]
            # show the approach to the path at true scale: up to where |e_y| has fallen to
            # 2 % of its peak (the rest of a straight-line run is a straight line)
            end = len(t)
            curve = reference_path(scenario, path) if path else None
            if curve is not None and isinstance(curve, path_paths.Line):
                curve = None  # the line: drawn below, the approach only
            if curve is None and path and f"{path}.e_y" in result.names:
                e = np.abs(result[f"{path}.e_y"])
                big = np.nonzero(e > 0.02 * e.max())[0] if e.max() > 0 else []
                if len(big):
                    end = min(len(t), int(big[-1] * 1.2) + 2)
            fig.set_size_inches(*((10, 3.6) if curve is None else (7, 6)))
            ax.plot(x[:end], y[:end], label="guide point R")
            if curve is not None:  # a curved path: the whole run and the whole path
                cx, cy = curve.sample(800)
                ax.plot(cx, cy, "k--", lw=1, label="reference path")
            elif path:
                lx = _param(scenario, path, PATH_PORTS, "line_x")
                ly = _param(scenario, path, PATH_PORTS, "line_y")
                lh = _param(scenario, path, PATH_PORTS, "line_heading")
                span = np.array([x[:end].min() - 0.2, x[:end].max() + 0.2]) - lx
                ax.plot(
                    lx + span * math.cos(lh),
                    ly + span * math.sin(lh),
                    "k--",
                    lw=1,
                    label="reference line",
                )
            wheelbase = _param(scenario, plant, PLANT_PORTS, "wheelbase")
            half_track = _param(scenario, plant, PLANT_PORTS, "rear_half_track")
            radius = _param(scenario, plant, PLANT_PORTS, "wheel_radius")
            for k in np.linspace(0, end - 1, 6).astype(int):
                segs = _vehicle_outline(
                    x[k],
                    y[k],
                    result[f"{plant}.theta"][k],
                    result[f"{plant}.alpha"][k],
                    wheelbase,
                    half_track,
                    radius,
                )
                for a, b in segs:
                    ax.plot([a[0], b[0]], [a[1], b[1]], color="tab:red", lw=1)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_title(
                f"{scenario.name}: trajectory to t = {t[end - 1]:.1f} s, true scale "
                "(vehicle at 6 instants)"
            )
        elif kind == "cross_track" and path:
            ax.plot(t, 1e3 * result[f"{path}.e_y"], label="e_y, co-simulation")
            ref = cross_track_reference(result, scenario)
            if ref is not None:
                ax.plot(
                    t, 1e3 * ref, "k--", lw=1, label="e_y,ref: triple-pole solution of eq. (12)"
                )
            ax.set_xlabel("time [s]")
            ax.set_ylabel("cross-track error e_y [mm]")
            ax.set_title(f"{scenario.name}: cross-track error")
        elif kind == "steering" and plant:
            ax.plot(t, result[f"{plant}.alpha"], label="alpha (plant)")
            if path and f"{path}.alpha_ref" in result.names:
                ax.plot(t, result[f"{path}.alpha_ref"], "--", label="alpha_ref, eq. (13)")
            ax.set_xlabel("time [s]")
            ax.set_ylabel("steering angle [rad]")
            ax.set_title(f"{scenario.name}: steering")
        elif kind == "velocity_loop" and plant and motor:
            ax.plot(t, result[f"{plant}.omega_steer"], label="Omega: steering motor speed")
            ax.plot(
                t,
                result[f"{motor}.omega_steer_model"],
                "--",
                label="Omega*: reference model, eq. (8)",
            )
            if f"{motor}.omega_steer_target" in result.names:
                ax.plot(
                    t, result[f"{motor}.omega_steer_target"], ":", color="gray", label="Omega_ref"
                )
            ax.set_xlabel("time [s]")
            ax.set_ylabel("angular velocity [rad/s]")
            ax.set_title(f"{scenario.name}: velocity loop with acceleration feedback")
        elif kind == "speed" and plant:
            ax.plot(t, result[f"{plant}.v"], label="v (plant)")
            ax.set_xlabel("time [s]")
            ax.set_ylabel("speed of R [m/s]")
        else:
            plt.close(fig)
            continue
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        target = out_dir / f"{scenario.name}_{kind}.png"
        fig.savefig(target, dpi=110)
        plt.close(fig)
        written.append(target)
    return written
