"""Two builds of one pythonfmu FMU (same script and class name, different code) in one process.

pythonfmu imports an FMU's script by its plain module name, once per process: the second
build would silently run the first's code. The master must detect it and either refuse
(``CoSimulation.run``) or run the run in a process of its own (``api.simulate``, ``wmr-cosim
run``, ``compare``, sweeps). The two FMUs here differ in one constant only.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from wmr_cosim.engine.module_clash import ModuleClashError
from wmr_cosim.errors import FMULoadError
from wmr_cosim.master import CoSimulation, InstanceSpec

SCRIPT = """
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real

LEVEL = {level}


class TstLevel(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.register_variable(
            Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                 getter=lambda: LEVEL)
        )

    def do_step(self, current_time, step_size):
        return True
"""


@pytest.fixture(scope="module")
def two_builds(tmp_path_factory: pytest.TempPathFactory) -> dict[float, Path]:
    """The same script ``tst_level.py`` built with LEVEL = 1.0 and with LEVEL = 2.0."""
    root = tmp_path_factory.mktemp("clash")
    jobs = []
    for level in (1.0, 2.0):
        folder = root / f"src{int(level)}"
        folder.mkdir()
        (folder / "tst_level.py").write_text(SCRIPT.format(level=level))
        (root / f"out{int(level)}").mkdir()
        jobs.append([str(folder / "tst_level.py"), str(root / f"out{int(level)}")])
    code = (
        "import json, sys\n"
        "from pythonfmu.builder import FmuBuilder\n"
        "for script, dest in json.loads(sys.argv[1]):\n"
        "    print(FmuBuilder.build_FMU(script, dest=dest))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, json.dumps(jobs)], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    paths = [Path(line) for line in done.stdout.split()]
    return {1.0: paths[0], 2.0: paths[1]}


def _sim(*fmus: Path) -> CoSimulation:
    return CoSimulation(
        [InstanceSpec(f"level{k}", fmu) for k, fmu in enumerate(fmus)],
        [],
        stop_time=0.02,
        base_step=0.01,
    )


def _level_in_a_fresh_process(fmu: Path) -> float:
    code = (
        "import sys\n"
        "from wmr_cosim.master import CoSimulation, InstanceSpec\n"
        "r = CoSimulation([InstanceSpec('a', sys.argv[1])], [], stop_time=0.02,"
        " base_step=0.01).run()\n"
        "print(r['a.y'][-1], flush=True)\n"
        "import os; os._exit(0)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(fmu)], capture_output=True, text=True, check=True
    )
    return float(done.stdout)


def test_the_two_builds_really_differ(two_builds):
    # independent fact: each FMU alone, in a process of its own
    assert _level_in_a_fresh_process(two_builds[1.0]) == 1.0
    assert _level_in_a_fresh_process(two_builds[2.0]) == 2.0


def test_master_refuses_to_run_a_second_build_of_a_loaded_module(two_builds):
    first = _sim(two_builds[1.0]).run()
    assert first["level0.y"][-1] == 1.0
    sim = _sim(two_builds[2.0])
    assert sim.module_clashes(), "the clash must be visible before the run"
    with pytest.raises(ModuleClashError) as info:
        sim.run()
    message = str(info.value)
    assert "tst_level" in message and str(two_builds[1.0]) in message
    assert "own process" in message and "--isolate" in message
    assert isinstance(info.value, FMULoadError)
    # the first build can still run here: the same code is no clash
    assert _sim(two_builds[1.0]).run()["level0.y"][-1] == 1.0


def test_two_builds_in_one_co_simulation_are_refused_at_check_time(two_builds):
    with pytest.raises(ModuleClashError, match="tst_level"):
        _sim(two_builds[1.0], two_builds[2.0]).check()


def test_api_runs_a_clashing_build_in_its_own_process(two_builds, tmp_path, caplog):
    from wmr_cosim import api
    from wmr_cosim.scenario import load

    _sim(two_builds[1.0]).run()  # tst_level (LEVEL = 1.0) is now loaded in this process
    scenario = tmp_path / "level.toml"
    scenario.write_text(
        "[scenario]\nname = 'level'\nstop_time = 0.02\nbase_step = 0.01\n"
        f"[instances.a]\nfmu = '{two_builds[2.0]}'\n"
    )
    result = api.simulate(load(scenario))
    assert result["a.y"][-1] == 2.0
    assert "own process" in caplog.text


def test_a_sweep_over_both_builds_runs_each_builds_own_code(two_builds, tmp_path):
    from wmr_cosim.results import Result
    from wmr_cosim.studies.sweep import run_sweep

    (tmp_path / "level.toml").write_text(
        "[scenario]\nname = 'level'\nstop_time = 0.02\nbase_step = 0.01\n"
        f"[instances.a]\nfmu = '{two_builds[1.0]}'\n"
    )
    (tmp_path / "both.toml").write_text(
        "base = 'level.toml'\n[sweep]\nmode = 'grid'\n"
        f"[grid]\n'instances.a.fmu' = ['{two_builds[1.0]}', '{two_builds[2.0]}']\n"
        "[output]\nkeep_results = [0, 1]\nplots = false\n"
    )
    out = tmp_path / "out"
    outcome = run_sweep(tmp_path / "both.toml", out, workers=1, progress=False, build=False)
    files = sorted((out / "results").glob("*.csv"))
    assert len(files) == 2, outcome
    # one worker ran both runs: the second needed a fresh process
    assert [Result.from_csv(f)["a.y"][-1] for f in files] == [1.0, 2.0]
