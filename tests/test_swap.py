"""Swapping components: another tool's FMU in place of PathController, by name or by port mapping.

The substitutes (tests/fmu_sources/swap_*.py, built once per session) are proportional
heading controllers: ``swap_heading`` has PathController's port names, ``swap_mapped`` the
same law on other names (``pos_y``, ``yaw``, ``steer_cmd`` ...), which a scenario maps with
``ports = { scenario_name = "fmu_variable_name" }``.
"""

from __future__ import annotations

import copy
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.cli import main as cli_main
from wmr_cosim.errors import ConnectionSpecError, ScenarioError
from wmr_cosim.scenario import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parent.parent
SOURCES = Path(__file__).parent / "fmu_sources"
FIG4 = REPO / "scenarios" / "paper_fig4.toml"
MAPPING = {
    "x": "pos_x",
    "y": "pos_y",
    "theta": "yaw",
    "v": "speed",
    "alpha_ref": "steer_cmd",
    "v_ref": "speed_cmd",
}
GAINS = {"k_y": 2.0, "k_theta": 1.0, "v_cruise": 0.167}
STOP = 10.0  # s: the substitute's loop (damping 0.88) has settled to ~1 % of e_y0 by then


@pytest.fixture(scope="session")
def swap_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """tests/fmu_sources/swap_*.py built in a child process: script stem -> .fmu path."""
    dest = tmp_path_factory.mktemp("swap_fmus")
    scripts = sorted(str(p) for p in SOURCES.glob("swap_*.py"))
    code = (
        "import sys\n"
        "from pythonfmu.builder import FmuBuilder\n"
        "for script in sys.argv[2:]:\n"
        "    print(FmuBuilder.build_FMU(script, dest=sys.argv[1]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(dest), *scripts], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    paths = [Path(line) for line in done.stdout.split()]
    return {Path(s).stem: p for s, p in zip(scripts, paths, strict=True)}


def fig4_data(path_table: dict) -> dict:
    """The Fig. 4 scenario as a dict, with [instances.path] replaced and a shorter run."""
    data = tomllib.loads(FIG4.read_text())
    data = copy.deepcopy(data)
    data["scenario"]["stop_time"] = STOP
    data["instances"]["path"] = path_table
    data.pop("plots", None)
    return data


def run(data: dict):
    sim = parse_scenario(data).cosimulation()
    with sim:
        return sim.run()


def test_substitute_with_the_same_port_names_steers_the_robot_back(swap_fmus, built_fmus):
    result = run(
        fig4_data({"fmu": str(swap_fmus["swap_heading"]), "step_multiple": 10, "parameters": GAINS})
    )
    y = result["plant.y"]
    assert y[0] == pytest.approx(0.05)
    assert abs(y[-1]) < 0.002  # back on the line within 10 s
    assert np.max(np.abs(y)) < 0.08  # and no excursion on the way
    assert "path.alpha_ref" in result and "path.e_y" not in result  # the substitute's outputs
    # the substitute commands the law it implements (alpha_ref is recorded after its step,
    # so it is the law at the previous path step, 10 ms earlier)
    t = result.time
    k = int(np.searchsorted(t, 5.0))
    theta, y_prev = result["plant.theta"], result["plant.y"]
    expected = np.clip(-2.0 * y_prev[k - 1] - theta[k - 1], -0.5, 0.5)
    assert result["path.alpha_ref"][k] == pytest.approx(expected, abs=2e-3)


def test_port_mapping_gives_the_same_run_as_matching_names(swap_fmus, built_fmus):
    by_name = run(
        fig4_data({"fmu": str(swap_fmus["swap_heading"]), "step_multiple": 10, "parameters": GAINS})
    )
    mapped = run(
        fig4_data(
            {
                "fmu": str(swap_fmus["swap_mapped"]),
                "step_multiple": 10,
                "parameters": GAINS,
                "ports": MAPPING,
                "unconnected_inputs": ["yaw_deg"],  # the FMU's spare input, unused here
            }
        )
    )
    for name in ("plant.x", "plant.y", "plant.theta", "plant.alpha", "motor.u_steer"):
        assert np.array_equal(by_name[name], mapped[name]), name
    # the master sees the FMU's own names: its outputs are recorded under them
    assert np.array_equal(by_name["path.alpha_ref"], mapped["path.steer_cmd"])


def test_mapped_names_apply_to_parameters_sources_and_record(swap_fmus, built_fmus):
    data = fig4_data(
        {
            "fmu": str(swap_fmus["swap_mapped"]),
            "step_multiple": 10,
            # a parameter under a scenario name, mapped like a port
            "parameters": {"k_y": 2.0, "cruise": 0.1},
            "ports": {**MAPPING, "cruise": "v_cruise"},
            "unconnected_inputs": ["yaw_deg"],
        }
    )
    data["scenario"]["stop_time"] = 0.5
    data["record"] = {"variables": ["path.alpha_ref", "path.v_ref", "plant.v"]}
    result = run(data)
    assert result.variables == ["path.steer_cmd", "path.speed_cmd", "plant.v"]
    assert np.all(result["path.speed_cmd"] == 0.1)


def test_swap_from_a_toml_file_with_a_ports_table(tmp_path, swap_fmus, built_fmus):
    text = FIG4.read_text()
    start = text.index("[instances.path]")
    end = text.index("[connections]")
    fmu = tmp_path / "controller.fmu"
    fmu.write_bytes(swap_fmus["swap_mapped"].read_bytes())
    table = (
        "[instances.path]\n"
        'fmu = "controller.fmu"   # relative to this file\n'
        "step_multiple = 10\n"
        'unconnected_inputs = ["yaw_deg"]\n'
        "[instances.path.parameters]\n"
        "k_y = 2.0\n"
        "[instances.path.ports]\n" + "".join(f'{k} = "{v}"\n' for k, v in MAPPING.items()) + "\n"
    )
    scenario = tmp_path / "swapped.toml"
    scenario.write_text(
        text[:start].replace("stop_time = 20.0", "stop_time = 1.0") + table + text[end:]
    )
    loaded = load_scenario(scenario)
    assert loaded.instances["path"].ports == MAPPING
    assert loaded.fmu_variable("path.alpha_ref") == "path.steer_cmd"
    assert loaded.fmu_variable("plant.x") == "plant.x"
    out = tmp_path / "out"
    assert cli_main(["run", str(scenario), "--out", str(out), "--no-plot", "-q"]) == 0
    assert (out / "results.csv").read_text().splitlines()[0].count("path.steer_cmd") == 1


# --- mismatches are reported clearly -----------------------------------------------------------


def test_missing_port_names_are_reported(swap_fmus, built_fmus):
    data = fig4_data({"fmu": str(swap_fmus["swap_mapped"]), "step_multiple": 10})
    with pytest.raises(ConnectionSpecError) as err:
        parse_scenario(data).cosimulation().check()
    text = str(err.value)
    assert "plant.x -> path.x" in text
    assert "instance 'path' (SwapMapped.fmu) has no variable 'x'" in text


def test_mapping_to_a_variable_that_does_not_exist_is_reported(swap_fmus, built_fmus):
    ports = {**MAPPING, "theta": "heading"}
    data = fig4_data({"fmu": str(swap_fmus["swap_mapped"]), "step_multiple": 10, "ports": ports})
    with pytest.raises(ConnectionSpecError, match="has no variable 'heading'"):
        parse_scenario(data).cosimulation().check()


def test_causality_mismatch_is_reported(swap_fmus, built_fmus):
    # alpha_ref (an output of PathController) mapped onto the substitute's input yaw
    ports = {k: v for k, v in MAPPING.items() if k != "theta"} | {"alpha_ref": "yaw"}
    data = fig4_data({"fmu": str(swap_fmus["swap_mapped"]), "step_multiple": 10, "ports": ports})
    data["connections"].pop("path.theta")
    with pytest.raises(ConnectionSpecError) as err:
        parse_scenario(data).cosimulation().check()
    assert "source 'path.yaw' has causality input; it must be an output" in str(err.value)


def test_unit_mismatch_is_reported(swap_fmus, built_fmus):
    ports = {**MAPPING, "theta": "yaw_deg"}
    data = fig4_data({"fmu": str(swap_fmus["swap_mapped"]), "step_multiple": 10, "ports": ports})
    with pytest.raises(ConnectionSpecError) as err:
        parse_scenario(data).cosimulation().check()
    assert "unit mismatch, 'plant.theta' is in rad but 'path.yaw_deg' expects deg" in str(err.value)


def test_bad_ports_tables_name_the_file_and_field(tmp_path):
    path = tmp_path / "bad.toml"
    data = fig4_data({"fmu": "PathController", "ports": {"x": 3}})
    with pytest.raises(ScenarioError, match=r"bad\.toml: instances\.path\.ports\.x: expected"):
        parse_scenario(data, path)
    data = fig4_data({"fmu": "PathController", "ports": {"x": "a", "y": "a"}})
    with pytest.raises(ScenarioError, match="already mapped from 'x'"):
        parse_scenario(data, path)
    data = fig4_data({"fmu": "PathController", "ports": ["x"]})
    with pytest.raises(ScenarioError, match="instances.path.ports: expected dict"):
        parse_scenario(data, path)


def test_swapped_scenario_exports_to_ssp_with_the_fmu_names(tmp_path, swap_fmus, built_fmus):
    from wmr_cosim.scenario.ssp import export_ssp, load_ssp

    data = fig4_data(
        {
            "fmu": str(swap_fmus["swap_mapped"]),
            "step_multiple": 10,
            "parameters": GAINS,
            "ports": MAPPING,
            "unconnected_inputs": ["yaw_deg"],  # the FMU's spare input, unused here
        }
    )
    data["scenario"]["stop_time"] = 1.0
    scenario = parse_scenario(data)
    ssp = export_ssp(scenario, tmp_path / "swapped.ssp")
    again = load_ssp(ssp, extract_dir=tmp_path / "x")
    assert ("plant.x", "path.pos_x") in again.connections
    assert again.instances["path"].parameters["v_cruise"] == 0.167
    a, b = run(data), again.cosimulation().run()
    assert np.array_equal(a["plant.y"], b["plant.y"])
