"""The design report: step limits, the text and JSON report, the plots."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_cosim.robot.design.gains import (
    DEFAULT_SEPARATION,
    DEFAULT_TOLERANCE,
    STATE_NAMES,
    Gains,
    MotorModel,
    Pole,
    design_gains,
    fmt_c,
    motor_models,
    reference_poles,
)
from wmr_cosim.robot.design.linear import DesignCheck, check_design
from wmr_cosim.robot.design.loop import LoopSetup, loop_setup, plant_parameters, scenario_roles
from wmr_cosim.robot.design.sampled import (
    Linearization,
    SampledLoop,
    linearize_components,
    sampled_loop,
    spectral_radius,
    step_limit,
)
from wmr_cosim.robot.roles import port_defaults
from wmr_cosim.scenario import Scenario


def without_coulomb(setup: LoopSetup) -> LoopSetup:
    """``setup`` with the plant's Coulomb friction removed.

    Linearized at a standstill of the steering shaft, the regularised Coulomb friction
    c tanh(omega / eps) acts like a viscous damper c / eps (1000 x the real viscous friction
    with the defaults). That holds only while |omega| stays well inside eps; for motions well
    beyond it the slope is gone, which this variant models.

    Args:
        setup: the resolved loop.
    """
    return replace(setup, plant=setup.plant.replace(coulomb_drive=0.0, coulomb_steer=0.0))


@dataclass(frozen=True)
class StepLimit:
    """Predicted largest stable base step of one algorithm [s] and what limits it."""

    algorithm: str
    small_signal: float  # linearized as is (friction's regularised slope included)
    large_motion: float  # Coulomb friction's slope removed (motions well beyond its ramp)
    critical: str  # "drive" or "steer": the motor whose fast mode reaches |z| = 1 first
    rho_at_base_step: float  # spectral radius per base step at the scenario's base step

    @property
    def limit(self) -> float:
        """The smaller of the two: stable for small and for large motions below it."""
        return min(self.small_signal, self.large_motion)


def step_limits(setup: LoopSetup, algorithm: str, lin: Linearization | None = None) -> StepLimit:
    """:func:`step_limit` for the loop as linearized and for :func:`without_coulomb`.

    Args:
        setup: the resolved loop.
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations for ``setup`` (None: computed here).
    """
    lin = lin or linearize_components(setup)
    small = step_limit(setup, algorithm, lin)
    large = step_limit(without_coulomb(setup), algorithm)
    critical = "-"
    if math.isfinite(small):
        _, share = sampled_loop(setup, small * (1 + 1e-4), algorithm, lin).critical_mode()
        critical = "drive" if share > 0.5 else "steer"
    rho = spectral_radius(setup, setup.base_step, algorithm, lin)
    return StepLimit(algorithm, small, large, critical, rho)


@dataclass
class DesignReport:
    """Everything ``wmr-cosim design`` prints: gains, poles, check and step limits."""

    scenario: str
    k: float
    separation: float
    motors: tuple[MotorModel, MotorModel]
    designed: Gains
    reference: dict[str, list[Pole]]
    analysed: Gains | None = None  # the gains the check and the limits are for
    analysed_label: str = ""
    setup: LoopSetup | None = None
    check: DesignCheck | None = None
    limits: dict[str, StepLimit] = field(default_factory=dict)
    lin: Linearization | None = None

    def to_json(self) -> dict[str, Any]:
        """The report as JSON-ready data (complex numbers as [re, im])."""

        def gains(g: Gains) -> dict[str, float]:
            return {"kp": g.kp, "k1": g.k1, "k0": g.k0, "kv": g.kv, "ka": g.ka}

        out: dict[str, Any] = {
            "scenario": self.scenario,
            "k": self.k,
            "separation": self.separation,
            "motors": [
                {
                    "name": m.name,
                    "inertia": m.inertia,
                    "accel_per_volt": m.accel_per_volt,
                    "damping": m.damping,
                    "electrical_pole": m.electrical_pole,
                }
                for m in self.motors
            ],
            "designed_gains": gains(self.designed),
            "reference_poles": {
                eq: [_jsonable_c(p.value) for p in poles] for eq, poles in self.reference.items()
            },
        }
        if self.check is not None and self.analysed is not None and self.setup is not None:
            out["analysed"] = {"what": self.analysed_label, "gains": gains(self.analysed)}
            out["check"] = {
                "stable": self.check.stable,
                "eigenvalues": [_jsonable_c(z) for z in self.check.eigenvalues],
                "pairs": [
                    {
                        "source": t.source,
                        "design": _jsonable_c(t.value),
                        "eigenvalue": _jsonable_c(v),
                        "moved": moved,
                    }
                    for t, v, moved in self.check.matches
                ],
                "separations": self.check.separations,
                "warnings": self.check.warnings,
            }
            out["base_step"] = self.setup.base_step
            out["step_multiples"] = self.setup.multiples
            out["step_limits"] = {
                a: {
                    "small_signal": lim.small_signal,
                    "large_motion": lim.large_motion,
                    "limit": lim.limit,
                    "critical_motor": lim.critical,
                    "rho_at_base_step": lim.rho_at_base_step,
                }
                for a, lim in self.limits.items()
            }
        return out


def run_design(
    scenario: Scenario,
    k: float | None = None,
    separation: float = DEFAULT_SEPARATION,
    tolerance: float = DEFAULT_TOLERANCE,
    scenario_gains: bool = False,
) -> DesignReport:
    """Design, check and predict for ``scenario``; the check and limits need a path instance.

    ``k`` defaults to the scenario's path pole (1 1/s if there is none). The check and the
    step limits are for the designed gains, or for the scenario's own with ``scenario_gains``.

    Args:
        scenario: a loaded scenario.
        k: the path pole [1/s] (None: the scenario's).
        separation: N, each loop N times faster than the next.
        tolerance: see :func:`check_design`.
        scenario_gains: check and predict for the scenario's gains, not the designed.
    """
    p = plant_parameters(scenario)
    roles = scenario_roles(scenario)
    if k is None:
        k = 1.0
        if "path" in roles:
            cp = {**port_defaults(PATH_PORTS), **scenario.instances[roles["path"]].parameters}
            if int(cp["gain_mode"]) == 0:
                k = float(cp["k"])
    motors = motor_models(p)
    designed = design_gains(p, k, separation)
    report = DesignReport(
        scenario.name, k, separation, motors, designed, reference_poles(designed, motors)
    )
    if "path" not in roles:
        return report
    setup = loop_setup(scenario)
    if not scenario_gains:
        setup = setup.with_gains(designed)
    report.setup = setup
    report.analysed = setup.gains
    report.analysed_label = "the scenario's own gains" if scenario_gains else "the designed gains"
    report.check = check_design(setup, separation, tolerance)
    report.lin = linearize_components(setup, report.check.operating_point)
    report.limits = {a: step_limits(setup, a, report.lin) for a in ("gauss-seidel", "jacobi")}
    return report


def format_report(report: DesignReport) -> str:
    """The report as the text ``wmr-cosim design`` prints.

    Args:
        report: from :func:`run_design`.
    """
    out: list[str] = []
    add = out.append
    d = report.designed
    add(
        f"design for scenario {report.scenario}: path pole k = {report.k:g} 1/s, separation "
        f"N = {report.separation:g}"
    )
    add("  motors (load reflected to the shaft, armature inductance neglected):")
    for m in report.motors:
        add(
            f"    {m.name:6s} J = {m.inertia:.4g} kg m^2, b = kt/(R J) = {m.accel_per_volt:.4g} "
            f"rad/(s^2 V), a = {m.damping:.3g} 1/s, R/L = {m.electrical_pole:.4g} 1/s"
        )
    slow = min(report.motors, key=lambda m: m.accel_pole(d.ka))
    add("  gains:")
    add(f"    kp = 3k   = {d.kp:<10.6g} 1/s      eq. (12); also the steering loop, eqs. (9)-(10)")
    add(f"    k1 = 3k^2 = {d.k1:<10.6g} 1/s^2")
    add(f"    k0 = k^3  = {d.k0:<10.6g} 1/s^3")
    add(f"    kv = N kp = {d.kv:<10.6g} 1/s      eq. (8)")
    add(
        f"    ka        = {d.ka:<10.6g} V s/rad  eq. (7): {slow.name} motor (the slower) "
        f"b ka + a = N kv"
    )
    add("  reference-model poles [1/s]:")
    for eq, poles in report.reference.items():
        text = ", ".join(
            fmt_c(p.value)
            + (
                f" ({p.block})"
                if p.block in ("drive", "steer") and p.group in ("acceleration", "armature")
                else ""
            )
            for p in poles
        )
        add(f"    {eq:14s} {text}")
    if report.check is None or report.setup is None or report.analysed is None:
        add("  (no PathController in this scenario: no closed-loop check, no step limit)")
        return "\n".join(out)

    setup, check, g = report.setup, report.check, report.analysed
    op = check.operating_point
    assert op is not None
    add("")
    add(
        f"check with {report.analysed_label} (ka = {g.ka:.4g} V s/rad, kv = {g.kv:.4g} 1/s, "
        f"kp = {g.kp:.4g} 1/s): the closed loop linearized about straight-line motion at "
        f"v = {setup.path['v_cruise']:g} m/s"
    )
    add(
        "  operating point: "
        + ", ".join(f"{n} = {v:.4g}" for n, v in zip(STATE_NAMES, op.state, strict=True))
        + f"; u_drive = {op.voltages[0]:.4g} V"
    )
    add(f"  {'closed loop [1/s]':22s} {'design [1/s]':14s} {'from':16s} moved")
    for target, value, moved in sorted(check.matches, key=lambda m: (abs(m[1]), m[1].imag)):
        add(f"    {fmt_c(value):20s} {fmt_c(target.value):14s} {target.source:16s} {moved:6.1%}")
    add(f"  {'separations (inner / outer)':44s} design  closed loop")
    for s in check.separations:
        add(f"    {s['name']:42s} {s['reference']:6.3g}  {s['actual']:8.3g}")

    mult = ", ".join(f"{r} x{m}" for r, m in setup.multiples.items())
    add("")
    add(
        f"sampled-data loop at the scenario's step multiples ({mult}), zero-order hold, the "
        "master's call order:"
    )
    for algorithm, lim in report.limits.items():

        def ms(h: float) -> str:
            return f"{h * 1e3:.4g} ms" if math.isfinite(h) else "none up to 1 s"

        add(
            f"  {algorithm:12s} largest stable base step {ms(lim.limit)} (small signals "
            f"{ms(lim.small_signal)}, {lim.critical} motor first; motions beyond the friction "
            f"ramp {ms(lim.large_motion)})"
        )
        add(
            f"  {'':12s} at the scenario's {setup.base_step * 1e3:g} ms: rho = "
            f"{lim.rho_at_base_step:.6f} per step, {setup.base_step / lim.limit:.2f} of the limit"
        )
    warnings = list(check.warnings)
    lim = report.limits.get(setup.algorithm)
    if lim is not None and setup.base_step >= lim.limit:
        warnings.append(
            f"the scenario's base step {setup.base_step:g} s is at or beyond the "
            f"{setup.algorithm} limit {lim.limit:.4g} s: the co-simulation will not settle"
        )
    if warnings:
        add("")
        add("warnings:")
        out.extend(f"  - {w}" for w in warnings)
    return "\n".join(out)


def _jsonable_c(z: complex) -> list[float]:
    return [float(complex(z).real), float(complex(z).imag)]


def _moduli_per_step(loop: SampledLoop) -> np.ndarray:
    """|eigenvalue| per base step, |mu| ** (1 / period), without the map's numerical zeros.

    Held inputs that are overwritten before they are used give eigenvalues 0, which come out
    of the eigensolver as ~1e-17 (their period-th roots would look like real modes).
    """
    mu = np.abs(loop.eigenvalues)
    return mu[mu > 1e-12] ** (1.0 / loop.period)


def plot_design(report: DesignReport, out_dir: Path) -> list[Path]:
    """Draw ``design_poles.png`` and ``design_spectral_radius.png`` into ``out_dir``.

    Args:
        report: from :func:`run_design`.
        out_dir: folder for the PNG files.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if report.check is None or report.setup is None:
        return []
    setup, check = report.setup, report.check
    lin = report.lin or linearize_components(setup, check.operating_point)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    # poles: continuous (s-plane, symmetric-log real axis) and sampled (z-plane)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12.5, 5.0))
    colours = {"path": "C0", "velocity": "C1", "acceleration": "C2", "armature": "C3"}
    for target, value, _ in check.matches:
        col = colours[target.group]
        ax1.plot(target.value.real, target.value.imag, "x", color=col, ms=9, mew=2)
        ax1.plot(value.real, value.imag, "o", mfc="none", color=col, ms=8)
        ax1.annotate(
            "",
            xy=(value.real, value.imag),
            xytext=(target.value.real, target.value.imag),
            arrowprops={"arrowstyle": "->", "color": col, "lw": 0.8},
        )
    quartic = report.reference.get("eq. (12)+(11)", [])
    if report.analysed is not None:
        quartic = reference_poles(report.analysed, report.motors)["eq. (12)+(11)"]
    ax1.plot(
        [p.value.real for p in quartic],
        [p.value.imag for p in quartic],
        "+",
        color="0.3",
        ms=10,
        label="eq. (12) with eq. (11) for the steering",
    )
    for group, col in colours.items():
        ax1.plot([], [], "s", color=col, label=group)
    ax1.plot([], [], "kx", label="design (reference models)")
    ax1.plot([], [], "ko", mfc="none", label="linearized closed loop")
    ax1.set_xscale("symlog", linthresh=1.0)
    ax1.set_yscale("symlog", linthresh=1.0)
    ax1.axvline(0.0, color="k", lw=0.6)
    ax1.set_xlabel("Re s [1/s] (symmetric log)")
    ax1.set_ylabel("Im s [1/s] (symmetric log)")
    ax1.set_title("continuous closed loop: eigenvalues beside the design")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=7, loc="upper center")

    theta = np.linspace(0, 2 * np.pi, 400)
    ax2.plot(np.cos(theta), np.sin(theta), "k-", lw=0.8)
    # Multi-rate loops have a map per period only, whose eigenvalues hide where a mode
    # crosses (z = -1 per base step shows as +1 over an even period). The z-plane shows the
    # loop with every instance stepped every base step instead; its fast modes, which set
    # the limit, are the same loop of plant and motor.
    single = replace(setup, multiples=dict.fromkeys(setup.multiples, 1))
    lin1 = linearize_components(single, check.operating_point)
    j = 0
    spread = 0.0  # how far the single-rate limits are from the scenario's
    for algorithm, marker in (("gauss-seidel", "o"), ("jacobi", "s")):
        h_lim = step_limit(single, algorithm, lin1)
        own = report.limits[algorithm].small_signal
        if math.isfinite(h_lim) and math.isfinite(own):
            spread = max(spread, abs(h_lim / own - 1.0))
        steps = [0.97 * h_lim, 1.03 * h_lim] if math.isfinite(h_lim) else []
        if algorithm == "gauss-seidel":
            steps.insert(0, setup.base_step)
        for h in steps:
            loop = sampled_loop(single, h, algorithm, lin1)
            mu = loop.eigenvalues
            mu = mu[np.abs(mu) > 1e-12]
            ax2.plot(
                mu.real,
                mu.imag,
                marker,
                ms=5,
                mfc="none",
                color=f"C{j}",
                label=f"{algorithm}, h = {h * 1e3:.3g} ms, rho = {loop.spectral_radius:.4f}",
            )
            j += 1
    ax2.set_aspect("equal")
    ax2.set_xlim(-1.4, 1.4)  # an unstable mode far outside is told by its rho in the legend
    ax2.set_ylim(-1.15, 1.15)
    ax2.set_xlabel("Re z")
    ax2.set_ylabel("Im z")
    title = "sampled loop: eigenvalues per base step"
    if any(m != 1 for m in setup.multiples.values()):
        title += (
            "\n(all instances every base step; the limits differ from the multi-rate "
            f"scenario's by {100 * spread:.2g} %)"
        )
    ax2.set_title(title, fontsize=9)
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out_dir / "design_poles.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    # spectral radius against the base step
    finite = [lim.small_signal for lim in report.limits.values() if math.isfinite(lim.small_signal)]
    h_hi = 1.6 * max(finite) if finite else 0.1
    grid = np.geomspace(min(2e-4, 0.2 * setup.base_step), h_hi, 200)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12.5, 4.6))
    for j, (algorithm, lim) in enumerate(report.limits.items()):
        col = f"C{j}"
        radii, moduli = [], []
        for h in grid:
            mu = _moduli_per_step(sampled_loop(setup, float(h), algorithm, lin))
            radii.append(float(mu.max()))
            moduli.append(mu)
        ax1.plot(grid * 1e3, radii, "-", color=col, label=algorithm)
        if math.isfinite(lim.small_signal):
            ax1.axvline(lim.small_signal * 1e3, color=col, ls="--", lw=0.8)
            ax1.annotate(
                f"{lim.small_signal * 1e3:.3g} ms",
                (lim.small_signal * 1e3, 1.0),
                color=col,
                fontsize=8,
                xytext=(4, -14 - 12 * j),
                textcoords="offset points",
            )
        for h, mods in zip(grid, moduli, strict=True):
            ax2.plot(np.full(len(mods), h * 1e3), mods, ".", color=col, ms=1.5)
        ax2.plot([], [], ".", color=col, ms=6, label=algorithm)
    for ax in (ax1, ax2):
        ax.axhline(1.0, color="k", lw=0.8)
        ax.axvline(setup.base_step * 1e3, color="0.5", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel("base step h [ms]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    ax1.set_ylim(0.9, 1.5)
    ax1.set_ylabel("spectral radius per base step")
    ax1.set_title(
        f"spectral radius against the step (dotted: scenario's {setup.base_step * 1e3:g} ms)",
        fontsize=10,
    )
    ax2.set_yscale("log")
    ax2.set_ylim(0.05, 3.0)  # the period map hides smaller ones (numerical zeros)
    ax2.set_ylabel("|eigenvalue| per base step")
    ax2.set_title("moduli of all eigenvalues of the sampled loop", fontsize=10)
    fig.tight_layout()
    path = out_dir / "design_spectral_radius.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written
