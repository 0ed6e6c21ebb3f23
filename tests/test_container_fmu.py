"""``wmr-cosim export-fmu``: the closed loop as one FMU (fmpy's container FMU), run in
``fmpy.simulate_fmu`` against ``wmr-cosim run`` on the same scenario (issue 19).

The container binary is fmpy's and couples the nested FMUs its own way (not our master's
calls in our order), so the two agree closely but not bit for bit: measured on Fig. 4
single-rate over 1 s, |dx| 3.7e-6 m, |dy| 1.0e-6 m, |dtheta| 1.2e-5 rad, |de_y| 1.0e-6 m against
Gauss-Seidel; the bounds are about three times these.
"""

from __future__ import annotations

import re
from pathlib import Path

import fmpy
import numpy as np
from fmpy.validation import validate_fmu

from wmr_cosim.cli import main as cli_main
from wmr_cosim.engine.results import Result

ROOT = Path(__file__).resolve().parent.parent
TOL = {"plant.x": 1e-5, "plant.y": 3e-6, "plant.theta": 3e-5, "path.e_y": 3e-6}


def single_rate_fig4(tmp_path: Path) -> Path:
    """paper_fig4.toml for 1 s with every instance at the base step, recorded every step."""
    text = (ROOT / "scenarios" / "paper_fig4.toml").read_text()
    text = re.sub(r"step_multiple = \d+", "step_multiple = 1", text)
    text = re.sub(r"stop_time = [\d.]+", "stop_time = 1.0", text)
    text = re.sub(r"record_interval = [\d.]+", "record_interval = 0.001", text)
    path = tmp_path / "fig4_1ms.toml"
    path.write_text(text)
    return path


def test_exported_loop_runs_in_fmpy_like_wmr_cosim_run(tmp_path, built_fmus, capsys):
    scenario = single_rate_fig4(tmp_path)
    loop = tmp_path / "Loop.fmu"
    assert cli_main(["export-fmu", str(scenario), "-o", str(loop)]) == 0
    assert cli_main(["run", str(scenario), "--out", str(tmp_path / "run"), "--no-plot", "-q"]) == 0
    capsys.readouterr()
    assert validate_fmu(str(loop)) == []
    md = fmpy.read_model_description(str(loop))
    names = {v.name: v for v in md.modelVariables}
    assert names["path.k"].causality == "parameter"  # the scenario's parameters, settable
    assert names["plant.y0"].start == "0.05"
    assert float(md.defaultExperiment.stopTime) == 1.0
    theirs = fmpy.simulate_fmu(str(loop), output_interval=1e-3, output=list(TOL))
    ours = Result.from_csv(tmp_path / "run" / "results.csv")
    assert len(theirs) == len(ours)
    np.testing.assert_allclose(theirs["time"], ours["time"], atol=1e-9)
    for name, tol in TOL.items():
        assert np.max(np.abs(theirs[name] - ours[name])) < tol, name
