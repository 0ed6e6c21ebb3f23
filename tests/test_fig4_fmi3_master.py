"""Fig. 4 through the master with the FMI 3.0 editions and with the Model Exchange plant.

``scenarios/paper_fig4_fmi3.toml`` (all three components as FMI 3.0 co-simulation FMUs) and
``scenarios/paper_fig4_me.toml`` (the FMI 3.0 plant as model exchange under the master's
CVode, the controllers FMI 2.0) run as any scenario does. Oracles: the analytic triple pole
of eq. (12) (the issue's acceptance: max |e_y - eq. (12)| <= 5 mm, |e_y(20 s)| <= 1 mm), and
the FMI 2.0 scenario: the FMI 3.0 editions compute with the same model functions, so their
rows are the same to the bit; the ME plant integrates the same equations with another
integrator (CVode at rtol 1e-8 instead of the co-simulation plant's exponential substeps), and
Fig. 4 never reaches the steering end stops, so the two plants agree far below the 5 mm of
the acceptance: 1.2e-8 m in e_y measured, 1e-6 m asserted.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.scenario import load

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def eq12_triple_pole(t, k, e0, e_dot0):
    """e_y(t) of eq. (12) with the triple pole at -k (e_y''(0) = 0: alpha0 = 0)."""
    c0, c1, c2 = e0, e_dot0 + k * e0, (2 * k * e_dot0 + k * k * e0) / 2
    return (c0 + c1 * t + c2 * t * t) * np.exp(-k * t)


@pytest.fixture(scope="module")
def runs(built_fmus):
    out = {}
    for name in ("paper_fig4", "paper_fig4_fmi3", "paper_fig4_me"):
        scenario = load(SCENARIOS / f"{name}.toml")
        with scenario.cosimulation(rebuild=False) as sim:
            out[name] = (scenario, sim.instance_kinds(), sim.run())
    return out


def test_the_scenarios_run_the_editions_they_name(runs):
    assert set(runs["paper_fig4_fmi3"][1].values()) == {("3.0", "co-simulation")}
    kinds = runs["paper_fig4_me"][1]
    assert kinds["plant"] == ("3.0", "model-exchange")


@pytest.mark.parametrize("name", ["paper_fig4_fmi3", "paper_fig4_me"])
def test_fig4_acceptance_with_fmi3_editions(runs, name):
    scenario, _kinds, r = runs[name]
    p = scenario.instances["plant"].parameters
    k = scenario.instances["path"].parameters["k"]
    t = np.asarray(r["time"])
    ref = eq12_triple_pole(t, k, p["y0"], p["v0"] * math.sin(p["theta0"]))
    e_y = np.asarray(r["path.e_y"])
    assert np.max(np.abs(e_y - ref)) <= 5e-3
    assert abs(e_y[-1]) <= 1e-3
    assert t[-1] == pytest.approx(20.0, abs=1e-12)


def test_the_three_plant_editions_agree(runs):
    fmi2, fmi3, me = (runs[n][2] for n in ("paper_fig4", "paper_fig4_fmi3", "paper_fig4_me"))
    assert fmi2.names == fmi3.names
    for name in fmi2.names:
        np.testing.assert_array_equal(np.asarray(fmi3[name]), np.asarray(fmi2[name]))
    e_y_cs, e_y_me = np.asarray(fmi2["path.e_y"]), np.asarray(me["path.e_y"])
    assert np.max(np.abs(e_y_me - e_y_cs)) <= 1e-6


@pytest.mark.parametrize("name", ["paper_fig4_fmi3", "paper_fig4_me"])
def test_fmi3_scenarios_survive_ssp_export_and_import(built_fmus, tmp_path, name):
    from dataclasses import replace

    from wmr_cosim.scenario.ssp import export_ssp, load_ssp

    scenario = replace(load(SCENARIOS / f"{name}.toml"), stop_time=0.05)
    back = load_ssp(export_ssp(scenario, tmp_path / f"{name}.ssp"), extract_dir=tmp_path / "x")
    for inst, original in scenario.instances.items():
        assert back.instances[inst].interface in (original.interface, "co-simulation")
        assert back.instances[inst].solver == original.solver
    with scenario.cosimulation(rebuild=False) as sim:
        a = sim.run()
    with back.cosimulation(rebuild=False) as sim:
        b = sim.run()
    for column in a.names:
        np.testing.assert_array_equal(np.asarray(a[column]), np.asarray(b[column]))


@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_native_plant_through_model_exchange_agrees_with_its_co_simulation(built_fmus, fmi_version):
    from dataclasses import replace

    from wmr_cosim.engine.solver_options import SolverSettings

    base = replace(load(SCENARIOS / "paper_fig4_native.toml"), stop_time=5.0)
    for inst in base.instances.values():
        inst.fmi_version = fmi_version
    me = replace(base, instances={k: replace(v) for k, v in base.instances.items()})
    me.instances["plant"].interface = "model-exchange"
    me.instances["plant"].solver = SolverSettings(rtol=1e-8, max_step=1e-3)
    runs = []
    for scenario in (base, me):
        with scenario.cosimulation(rebuild=False) as sim:
            kinds = sim.instance_kinds()
            runs.append(sim.run())
    assert kinds["plant"] == (fmi_version, "model-exchange")
    e_cs, e_me = (np.asarray(r["path.e_y"]) for r in runs)
    assert np.max(np.abs(e_me - e_cs)) <= 1e-6  # the free motion of Fig. 4 (module docstring)


def test_compare_runs_variants_of_the_me_scenario(built_fmus, tmp_path):
    from wmr_cosim.studies.compare import Variant, compare

    scenario = load(SCENARIOS / "paper_fig4_me.toml")
    result = compare(
        scenario,
        {"k2": Variant(params={"path.k": 2.0})},
        stop_time=1.0,
        plot=False,
        out_dir=tmp_path,
    )
    base, k2 = result.runs
    assert base.label == "base" and k2.label == "k2"
    # a faster path loop (k = 2 1/s) pulls the cross-track error in faster
    assert k2.metrics["final_cross_track"] < base.metrics["final_cross_track"]
