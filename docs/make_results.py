"""Produce docs/results.md and docs/img/results_*.png: paths, controllers, the paper's claim.

Runs every comparison of ``docs/results.md`` with :func:`wmr_cosim.studies.compare.compare` (the
machinery of ``wmr-cosim compare``) and writes the tables, the figures and the conclusions,
which are worded from the numbers (thresholds below), so a change in the models shows up in
the text. About three minutes on two cores::

    python docs/make_results.py            # everything
    python docs/make_results.py --out DIR  # write DIR/results.md and DIR/img/ instead
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"

PI = {"motor": "PIMotorControl"}
PI_LOOPGAIN = ({"motor": "PIMotorControl"}, {"motor.gain_mode": 1})
STEER_X3 = {"plant.inertia_front": 0.015, "plant.inertia_rotor_steer": 6.0e-4}

# Two numbers count as "about the same" within this factor (conclusions of the text).
SAME = 1.5


def _variants(loopgain: bool = True) -> dict:
    from wmr_cosim.studies.compare import Variant

    out = {"PI": Variant(swap=dict(PI))}
    if loopgain:
        out["PI, loop gain of (7)"] = Variant(swap=dict(PI_LOOPGAIN[0]), params=PI_LOOPGAIN[1])
    return out


def _fmt(value: float, scale: float = 1.0, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    v = value * scale
    if v != 0 and (abs(v) >= 1000 or abs(v) < 0.01):
        return f"{v:.2e}"
    return f"{v:.{digits}g}"


def _table(rows: list[tuple[str, ...]], head: tuple[str, ...]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


class Study:
    """Runs comparisons into a scratch folder and keeps the figures asked for."""

    def __init__(self, out: Path, scratch: Path):
        self.out, self.scratch = out, scratch
        (out / "img").mkdir(parents=True, exist_ok=True)

    def run(self, key: str, scenario: str | Path, variants: dict, **kwargs):
        from wmr_cosim.studies.compare import compare

        started = time.perf_counter()
        table = compare(scenario, variants, out_dir=self.scratch / key, progress=False, **kwargs)
        print(f"{key}: {len(table.runs)} runs, {time.perf_counter() - started:.0f} s", flush=True)
        for run in table.runs:
            if run.error:
                raise SystemExit(f"{key}: {run.label} failed: {run.error}")
        return table

    def figure(self, key: str, kind: str) -> str:
        name = f"results_{key}_{kind}.png"
        shutil.copy2(self.scratch / key / f"compare_{kind}.png", self.out / "img" / name)
        return f"img/{name}"


# --------------------------------------------------------------------------------------------


def study_paths(st: Study) -> str:
    from wmr_cosim.studies.compare import Variant

    text = [
        "## 1. Paths and path controllers\n",
        "Each path is followed by the paper's path controller (`PathController`: eq. (13) "
        "plus the curvature feed-forward atan(l k_r)), by pure pursuit (`PurePursuit`, "
        "lookahead L_d = max(0.15 m, 1.5 s |v|)) and by Stanley (`Stanley`, k = 1 1/s on the "
        "front-axle error), all with the paper's motor control (acceleration feedback) and "
        "the same path parameters. The cross-track error e_y is that of the guide point R "
        "(the rear-axle mid-point) for all three.\n",
    ]
    head = (
        "controller",
        "RMS e_y [mm]",
        "max e_y [mm]",
        "final e_y [mm]",
        "max e_theta [rad]",
        "settling [s]",
        "peak alpha_ref [rad]",
        "RMS alpha_ref [rad]",
        "energy [J]",
    )
    variants = {
        "PurePursuit": Variant(swap={"path": "PurePursuit"}),
        "Stanley": Variant(swap={"path": "Stanley"}),
    }
    summary, stops = {}, {}
    for key, title in (
        ("circle", "Circle, R = 1 m, start 5 cm outside"),
        ("figure_eight", "Figure-eight (lemniscate of Bernoulli, a = 2 m), start 5 cm off"),
        ("waypoints", "Spline through 10 waypoints, stop at the end"),
    ):
        table = st.run(
            f"paths_{key}", SCENARIOS / f"{key}.toml", variants, base_label="PathController"
        )
        rows = []
        for run in table.runs:
            m = run.metrics
            rows.append(
                (
                    run.label,
                    _fmt(m["rms_cross_track"], 1e3),
                    _fmt(m["max_cross_track"], 1e3),
                    _fmt(m["final_cross_track"], 1e3),
                    _fmt(m["max_heading_error"]),
                    _fmt(m["settling_time"]),
                    _fmt(m["peak_steering_command"]),
                    _fmt(m["rms_steering_command"]),
                    _fmt(m["electrical_energy"]),
                )
            )
            summary[(key, run.label)] = m
            if key == "waypoints":
                from wmr_components.path_controller import paths

                course = paths.make_path(3, waypoints_file=str(SCENARIOS / "waypoints_course.csv"))
                stops[run.label] = float(run.result["path.e_x"][-1]) - course.length
        text += [
            f"### {title}\n",
            f"`wmr-cosim compare scenarios/{key}.toml --swap path=PurePursuit "
            "--swap path=Stanley`\n",
            _table(rows, head),
            f"![{key}: trajectories]({st.figure(f'paths_{key}', 'trajectory')})\n",
            f"![{key}: cross-track error]({st.figure(f'paths_{key}', 'cross_track')})\n",
        ]
        if key == "waypoints":
            text.append(f"![{key}: speed]({st.figure(f'paths_{key}', 'speed')})\n")
    # what the numbers say
    st_final = summary[("circle", "Stanley")]["final_cross_track"]
    pc_final = summary[("circle", "PathController")]["final_cross_track"]
    offset = 1.0 - math.sqrt(1.0 - 0.16**2)
    text.append(
        "What the runs show. On the circle the path controller and pure pursuit end on the "
        f"path (final |e_y| {_fmt(pc_final, 1e3)} mm and "
        f"{_fmt(summary[('circle', 'PurePursuit')]['final_cross_track'], 1e3)} mm: with R on "
        "the circle, the pursuit circle through the goal point is the path itself). Stanley "
        f"ends {_fmt(st_final, 1e3)} mm inside: it puts the front axle on the path, and R "
        f"then runs on the circle of radius sqrt(R^2 - l^2), {_fmt(offset, 1e3)} mm inside "
        "(l^2 / 2R). On the figure-eight and the spline, whose curvature changes all the "
        "time, the RMS errors are "
        + ", ".join(
            f"{label} {_fmt(summary[('figure_eight', label)]['rms_cross_track'], 1e3)} mm"
            for label in ("PathController", "PurePursuit", "Stanley")
        )
        + " (figure-eight). Pure pursuit, whose goal point lies ahead on the path, meets "
        "curvature changes early; the path controller's feed-forward atan(l k_r) is taken at "
        "R's own projection and reaches the wheel through the steering loop's lag "
        "1/kp = 0.33 s, consistent with its few millimetres where the curvature changes "
        "fastest (the crossing). In the approach from the initial offset pure pursuit and "
        "Stanley command more steering than eq. (13) (circle, spline) and pure pursuit "
        "settles faster. At the end of the spline all three stop on the last waypoint: "
        + ", ".join(f"{label} {_fmt(d, 1e3)} mm" for label, d in stops.items())
        + " past it along the path (braking at 0.05 m/s^2).\n"
    )
    return "\n".join(text)


# --------------------------------------------------------------------------------------------


def study_velocity_loop(st: Study) -> tuple[str, dict]:
    """Fig. 3: the steering motor's velocity loop, a 0.5 rad/s step, under variations."""
    text = [
        "## 2. The paper's claim, inner loop: the velocity loop of Fig. 3\n",
        "The steering motor's velocity loop alone (`scenarios/paper_fig3.toml`, a step of "
        "0.5 rad/s at 0.05 s) with acceleration feedback (eq. (7), ka = 300 V s/rad, "
        "kv = 30 1/s), with the plain PI tuned to the same bandwidth by pole-zero "
        "cancellation on the nominal motor (Kp = kv / b, Ki = kv a / b), and with a PI of "
        "the same loop gain as eq. (7) (Kp = ka, Ki = ka kv). The controllers keep their "
        "nominal tuning while the plant changes. Deviation from the reference model "
        "Omega*' = kv (Omega_ref - Omega*) of eq. (8):\n",
    ]
    conditions = {
        "nominal": {},
        "steering inertia x3": STEER_X3,
        "steering inertia x10": {
            "plant.inertia_front": 0.05,
            "plant.inertia_rotor_steer": 2.0e-3,
        },
        "steering friction x2": {"plant.viscous_steer": 2.0e-4, "plant.coulomb_steer": 2.0e-3},
    }
    head = ("plant", "controller", "max abs(Omega - Omega*) [rad/s]", "peak abs(u_steer) [V]")
    rows, numbers, figures = [], {}, []
    for i, (cond, params) in enumerate(conditions.items()):
        table = st.run(
            f"fig3_{i}",
            SCENARIOS / "paper_fig3.toml",
            _variants(),
            params=params,
            base_label="acceleration feedback",
            plot=False,
        )
        for run in table.runs:
            m = run.metrics
            numbers[(cond, run.label)] = m
            rows.append(
                (
                    cond,
                    run.label,
                    _fmt(m["max_steer_speed_model_error"]),
                    _fmt(m["peak_steer_voltage"]),
                )
            )
        if cond in ("nominal", "steering inertia x3"):
            figures.append(_plot_fig3(st, f"fig3_{i}", table, cond))
    text.append(_table(rows, head))
    text += [f"![Fig. 3 step, {c}]({f})\n" for c, f in figures]
    text.append(
        "Commands: `wmr-cosim compare scenarios/paper_fig3.toml --swap motor=PIMotorControl "
        '--swap "PI loop gain:motor=PIMotorControl,motor.gain_mode=1"`, with '
        "`--set plant.inertia_front=0.015 --set plant.inertia_rotor_steer=6e-4` for the "
        "threefold steering inertia.\n"
    )
    return "\n".join(text), numbers


def _plot_fig3(st: Study, key: str, table, cond: str) -> tuple[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.2))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, run in enumerate(table.runs):
        r = run.result
        ax.plot(r.time, r["plant.omega_steer"], color=colors[i], label=f"Omega: {run.label}")
    r = table.runs[0].result
    ax.plot(r.time, r["motor.omega_steer_model"], "k--", lw=1, label="Omega*: eq. (8)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("steering motor speed [rad/s]")
    ax.set_title(f"Fig. 3 step of 0.5 rad/s, {cond}")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    name = f"results_{key}_velocity_loop.png"
    fig.savefig(st.out / "img" / name, dpi=110)
    plt.close(fig)
    return cond, f"img/{name}"


# --------------------------------------------------------------------------------------------


CLAIM_SCENARIOS = (
    ("paper_fig4", "nominal"),
    ("mass_plus30", "mass +30 %"),
    ("mass_minus30", "mass -30 %"),
    ("steer_inertia_x3", "steering inertia x3"),
    ("friction_x2", "friction x2"),
    ("load_step", "15 N load from t = 1 s"),
)


def study_path_level(st: Study) -> tuple[str, dict]:
    text = [
        "## 3. The paper's claim, whole system: Fig. 4 under variations\n",
        "The paper's main job (`scenarios/paper_fig4.toml`: straight line, e_y0 = 0.05 m, "
        "e_y'0 = 0.043 m/s, k = 1 1/s) with the plant off its nominal values, the "
        "controllers tuned for the nominal plant. max abs(e_y - eq. (12)) is the distance "
        "from the designed triple-pole response; the speed error is v - v_ref; the drive "
        "and steering deviations are from the reference models (8) and (9) (alpha* is first "
        "order, the real steering loop second order, eq. (11): about 25 mrad of the steering "
        "deviation is in the design itself).\n",
    ]
    head = (
        "plant",
        "motor control",
        "max abs(e_y - (12)) [mm]",
        "settling [s]",
        "peak alpha_ref [rad]",
        "max abs(v - v_ref) [mm/s]",
        "max abs(Omega_d - Omega*) [rad/s]",
        "max abs(alpha - alpha*) [mrad]",
        "energy [J]",
    )
    rows, numbers, figures = [], {}, []
    for name, cond in CLAIM_SCENARIOS:
        table = st.run(
            f"claim_{name}",
            SCENARIOS / f"{name}.toml",
            _variants(),
            base_label="acceleration feedback",
        )
        for run in table.runs:
            m = run.metrics
            numbers[(cond, run.label)] = m
            rows.append(
                (
                    cond,
                    run.label,
                    _fmt(m["max_dev_eq12"], 1e3),
                    _fmt(m["settling_time"]),
                    _fmt(m["peak_steering_command"]),
                    _fmt(m["max_speed_error"], 1e3),
                    _fmt(m["max_drive_model_error"]),
                    _fmt(m["max_steer_model_error"], 1e3),
                    _fmt(m["electrical_energy"]),
                )
            )
        if name == "load_step":
            figures.append((f"{cond}: speed", st.figure(f"claim_{name}", "speed")))
        if name == "steer_inertia_x3":
            figures.append(
                (f"{cond}: cross-track error", st.figure(f"claim_{name}", "cross_track"))
            )
    text.append(_table(rows, head))
    text += [f"![{c}]({f})\n" for c, f in figures]
    text.append(
        "Each case is one command, e.g. `wmr-cosim compare scenarios/load_step.toml --swap "
        'motor=PIMotorControl --swap "PI loop gain:motor=PIMotorControl,motor.gain_mode=1"`.\n'
    )
    return "\n".join(text), numbers


def study_figure_eight(st: Study) -> tuple[str, dict]:
    text = [
        "### The same on the figure-eight\n",
        "The first 40 s of `scenarios/figure_eight.toml` (the steering works all the time), "
        "nominal, with threefold steering inertia and with a constant 15 N load:\n",
    ]
    head = (
        "plant",
        "motor control",
        "RMS e_y [mm]",
        "max abs(v - v_ref) [mm/s]",
        "max abs(alpha - alpha*) [mrad]",
        "max abs(Omega_s - Omega*) [rad/s]",
    )
    rows, numbers = [], {}
    for cond, params in (
        ("nominal", {}),
        ("steering inertia x3", STEER_X3),
        ("15 N load", {"plant.load_force": 15.0}),
    ):
        key = f"eight_{cond.split()[0]}"
        table = st.run(
            key,
            SCENARIOS / "figure_eight.toml",
            _variants(loopgain=False),
            params=params,
            stop_time=40.0,
            base_label="acceleration feedback",
            plot=False,
        )
        for run in table.runs:
            m = run.metrics
            numbers[(cond, run.label)] = m
            rows.append(
                (
                    cond,
                    run.label,
                    _fmt(m["rms_cross_track"], 1e3),
                    _fmt(m["max_speed_error"], 1e3),
                    _fmt(m["max_steer_model_error"], 1e3),
                    _fmt(m["max_steer_speed_model_error"]),
                )
            )
    text.append(_table(rows, head))
    return "\n".join(text), numbers


# --------------------------------------------------------------------------------------------


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else math.inf


def conclusions(fig3: dict, claim: dict, eight: dict) -> str:
    """The statement on acceleration feedback vs PI, worded from the numbers."""
    af, pi, pig = "acceleration feedback", "PI", "PI, loop gain of (7)"
    conds = [c for _, c in CLAIM_SCENARIOS]
    load, x3 = "15 N load from t = 1 s", "steering inertia x3"

    def worst(label: str, metric: str) -> float:
        return max(claim[(c, label)][metric] for c in conds)

    def ratios(metric: str) -> list[float]:
        return [_ratio(claim[(c, pi)][metric], claim[(c, af)][metric]) for c in conds]

    def fig3_dev(cond: str, label: str) -> float:
        return fig3[(cond, label)]["max_steer_speed_model_error"]

    speed, drive = ratios("max_speed_error"), ratios("max_drive_model_error")
    lines = ["## 4. What the runs show about acceleration feedback versus PI\n"]

    stiffer = min(speed) > SAME and min(drive) > SAME
    lines.append(
        "- **The velocity loops.** With acceleration feedback the drive speed stays within "
        f"{_fmt(worst(af, 'max_speed_error'), 1e3)} mm/s of its command in every case; the "
        f"PI tuned to the same bandwidth deviates {_fmt(min(speed), digits=2)} to "
        f"{_fmt(max(speed), digits=2)} times as much (under the 15 N load "
        f"{_fmt(claim[(load, pi)]['max_speed_error'], 1e3)} against "
        f"{_fmt(claim[(load, af)]['max_speed_error'], 1e3)} mm/s, "
        f"{_fmt(100 * claim[(load, pi)]['max_speed_error'] / 0.167, digits=2)} % against "
        f"{_fmt(100 * claim[(load, af)]['max_speed_error'] / 0.167, digits=2)} % of the "
        "speed), and the drive's deviation from its reference model (8) is "
        f"{_fmt(min(drive), digits=2)} to {_fmt(max(drive), digits=2)} times as large. "
        + (
            "The PI's speed recovers from the load only with its integral time 1/a "
            "(~10 s, the price of the cancellation tuning). For the motor loops the paper's "
            "claim holds: the loop gain b ka (~280 1/s) rejects the load, friction and mass "
            f"changes {_fmt(statistics.median(speed + drive), digits=2)} times better (median "
            "of the ratios) than a loop whose gain is its bandwidth kv = 30 1/s."
            if stiffer
            else "The two are within a factor "
            f"{SAME} of each other here: the runs do not show the claimed advantage."
        )
    )

    nominal_better = fig3_dev("nominal", pi) < fig3_dev("nominal", af)
    turned = [c for c in (x3, "steering inertia x10") if fig3_dev(c, pi) > fig3_dev(c, af)]
    kept = fig3_dev("steering friction x2", pi) < fig3_dev("steering friction x2", af)
    text = "- **Following the reference model.** "
    if nominal_better:
        text += (
            "With the nominal plant the PI follows eq. (8) more closely than acceleration "
            f"feedback ({_fmt(fig3_dev('nominal', pi))} against "
            f"{_fmt(fig3_dev('nominal', af))} rad/s after the step of Fig. 3): its closed "
            "loop is exactly kv / (s + kv) by construction, eq. (7) only tends to it for "
            "b ka >> kv. "
        )
    if turned:
        text += (
            f"With more steering inertia it is the other way round ({x3}: PI "
            f"{_fmt(fig3_dev(x3, pi))}, acceleration feedback {_fmt(fig3_dev(x3, af))} rad/s): "
            "the PI's bandwidth falls with b (to 10 1/s), eq. (7)'s much less. "
        )
    text += (
        "Doubled steering friction changes neither"
        + (" (the PI stays closer)." if kept else ".")
        + " At ten times the steering inertia b ka falls to 29 1/s, below kv, and all three "
        f"loops deviate alike ({_fmt(fig3_dev('steering inertia x10', af))}, "
        f"{_fmt(fig3_dev('steering inertia x10', pi))} and "
        f"{_fmt(fig3_dev('steering inertia x10', pig))} rad/s)."
    )
    lines.append(text)

    dev_af, dev_pi = worst(af, "max_dev_eq12"), worst(pi, "max_dev_eq12")
    settle = max(
        abs(claim[(c, pi)]["settling_time"] - claim[(c, af)]["settling_time"]) for c in conds
    )
    rms = [
        eight[(c, lab)]["rms_cross_track"]
        for c in ("nominal", "steering inertia x3")
        for lab in (af, pi)
    ]
    path_same = dev_pi < SAME * dev_af + 1e-3 and max(rms) < SAME * min(rms)
    lines.append(
        (
            "- **Path tracking hardly depends on it.** "
            if path_same
            else "- **Path tracking depends on it.** "
        )
        + "The largest distance from the designed response (12) over the six Fig. 4 cases is "
        f"{_fmt(dev_af, 1e3)} mm with acceleration feedback and {_fmt(dev_pi, 1e3)} mm with "
        f"the PI, against a 78 mm peak; the settling times differ by at most {_fmt(settle)} s; "
        f"on the figure-eight the RMS cross-track errors are {_fmt(rms[0], 1e3)} and "
        f"{_fmt(rms[1], 1e3)} mm nominally, {_fmt(rms[2], 1e3)} and {_fmt(rms[3], 1e3)} mm "
        "with threefold steering inertia. "
        + (
            "The cascade's separation does this: the steering-angle loop (kp = 3 1/s) and "
            "the path loop (k = 1 1/s) are ten and thirty times slower than either velocity "
            "loop, so a velocity loop three times slower or stiffer leaves them almost "
            "unchanged, and a speed error of a few per cent only rescales time along the "
            "path. For what the paper plots, the path errors, the PI tuned to the same "
            "bandwidth is as good; the advantage of acceleration feedback is in the motor "
            "loops themselves (speed under load, reference-model following off nominal)."
            if path_same
            else f"Acceleration feedback keeps the path closer to its design by more than "
            f"a factor {SAME}."
        )
    )

    hi = fig3[("nominal", pig)]
    lines.append(
        "- **Where the robustness comes from.** A PI with the gains of eq. (7) "
        "(Kp = ka, Ki = ka kv) has its characteristic polynomial and rejects the variations "
        f"as well (speed error {_fmt(worst(pig, 'max_speed_error'), 1e3)} mm/s at worst), "
        "but its proportional gain acts on the reference too: the 0.5 rad/s step of Fig. 3 "
        f"asks for {_fmt(300 * 0.5)} V, the amplifier saturates (peak "
        f"{_fmt(hi['peak_steer_voltage'])} V against "
        f"{_fmt(fig3[('nominal', af)]['peak_steer_voltage'])} V with eq. (7)), and the "
        "response is not the reference model (deviation "
        f"{_fmt(hi['max_steer_speed_model_error'])} rad/s). Eq. (7) is that stiff loop with "
        "the reference entering through the integral only (an I-P controller): high loop "
        "gain against disturbances, the slow reference model (8) for commands, and no "
        "acceleration sensor."
    )
    energy = max(
        abs(claim[(c, pi)]["electrical_energy"] / claim[(c, af)]["electrical_energy"] - 1)
        for c in conds
    )
    lines.append(
        f"- **Energy.** The electrical energy of the two differs by {_fmt(100 * energy, digits=2)} "
        "% at most: the load and the copper losses it causes set it, not the loop."
    )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run all studies and write results.md and the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="default: docs/")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="wmr_results_") as tmp:
        st = Study(args.out, Path(tmp))
        paths_text = study_paths(st)
        fig3_text, fig3 = study_velocity_loop(st)
        claim_text, claim = study_path_level(st)
        eight_text, eight = study_figure_eight(st)
    header = (
        "# Results: curved paths, other controllers, and the paper's robustness claim\n\n"
        "<!-- Generated by docs/make_results.py from the runs it makes; edit that script, "
        "then run `python docs/make_results.py` (about three minutes). -->\n\n"
        "Petrov's paper (IECON'91) follows a straight line and claims that the "
        "acceleration feedback of eq. (7) makes the motor loops reject parameter variations, "
        "coupling and resistive loads. This page runs the project's FMUs on curved paths "
        "(`docs/model.md`, section 4), compares the paper's path controller with pure "
        "pursuit and Stanley (`components/pure_pursuit/`, `components/stanley/`), and "
        "tests the claim against a plain PI velocity loop tuned to the same bandwidth "
        "(`components/pi_motor_control/`). All runs: Gauss-Seidel, 1 ms motor-plant step, "
        "path controllers at 10 ms, metrics of `wmr_cosim.robot.metrics` and "
        "`wmr_cosim.studies.compare` (SI units, shown in mm where marked), cross-track errors "
        "of the guide point R.\n"
    )
    body = [header, paths_text, fig3_text, claim_text, eight_text, conclusions(fig3, claim, eight)]
    (args.out / "results.md").write_text("\n".join(body))
    print(f"wrote {args.out / 'results.md'} in {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
