"""Extraction paths that need percent-encoding crashed the process (issue 18, item 2).

pythonfmu 0.7's ``fmi2Instantiate`` segfaults when the FMU's folder needs percent-encoding in
its ``file:`` URI. Instance names (and SSP component names, which become instance names) with
such characters must run; a temporary folder with them must be refused with a clear error
before any FMU is called. Every run here is a child process: before the fix it died with
SIGSEGV, which the test process must survive to report.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wmr_cosim.engine.extraction_paths import unsafe_characters

# the characters the issue lists, a non-ASCII letter and a tab
NASTY = "é%#?;\\\"'\t"

RUN = """
import json, sys
from wmr_cosim.master import CoSimulation, InstanceSpec
from wmr_cosim.errors import WmrCosimError
from wmr_cosim.sources import Constant
names, fmu = json.loads(sys.argv[1]), sys.argv[2]
try:
    r = CoSimulation([InstanceSpec(n, fmu) for n in names], [], stop_time=0.02,
                     sources={n + '.u': Constant(1.0) for n in names}, base_step=0.01).run()
    print(json.dumps([float(r[n + '.x'][-1]) for n in names]), flush=True)
except WmrCosimError as err:
    print('error:', err, flush=True)
import os; os._exit(0)
"""


def _run(names: list[str], fmu: Path, env: dict[str, str] | None = None):
    return subprocess.run(
        [sys.executable, "-c", RUN, json.dumps(names), str(fmu)],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=120,
    )


def test_instance_names_that_need_percent_encoding_run(helper_fmus):
    names = [f"a{c}b" for c in NASTY]
    done = _run(names, helper_fmus["tst_integrator"])
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    # x' = u = 1 from x(0) = 0: x = t (the integrator is explicit Euler, exact here)
    assert json.loads(done.stdout) == pytest.approx([0.02] * len(names), abs=1e-15)


@pytest.mark.parametrize("char", ["é", "%", "\t"])
def test_a_temporary_folder_that_needs_percent_encoding_is_refused_before_the_fmu_runs(
    helper_fmus, tmp_path, char
):
    tmpdir = tmp_path / f"t{char}mp"
    tmpdir.mkdir()
    done = _run(["a"], helper_fmus["tst_integrator"], {"TMPDIR": str(tmpdir)})
    assert done.returncode == 0, (done.returncode, done.stderr[-2000:])
    assert done.stdout.startswith("error:"), done.stdout
    assert "TMPDIR" in done.stdout and repr(char) in done.stdout
    assert list(tmpdir.iterdir()) == []  # nothing left behind


def test_safe_set_is_what_was_measured():
    assert unsafe_characters("/home/a user/x_y-z.1~") == []
    assert unsafe_characters("/tmp/é%x%") == ["é", "%"]
