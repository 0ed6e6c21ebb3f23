"""The Python recipes of docs/importing.md run as written (issue 19).

Each ```python block of the page runs, in order, in a folder that holds ``fig4.ssp`` made by
the command the page gives (``wmr-cosim export-ssp scenarios/paper_fig4.toml -o fig4.ssp``)
and ``fmus/`` (the built FMUs, every edition),
in a child interpreter of their own (the recipes import the FMUs' modules from folders that
fmpy, libcosim and Ecos extract and remove; in this process the master would then refuse to
run those FMUs, rightly, since it cannot compare the code), which ends with ``os._exit`` after
the last block (the FMUs' exit-time unload hook makes an interpreter's exit status unreliable).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from wmr_cosim.cli import main as cli_main

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "importing.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.DOTALL)


def test_the_page_has_the_recipes():
    blocks = python_blocks(PAGE.read_text())
    joined = "\n".join(blocks)
    assert len(blocks) >= 3
    for needed in ("fmpy_parameter_set", "log_output_level", "last_real_values",
                   "write_host_config", 'init(parameter_set="scenario")'):  # fmt: skip
        assert needed in joined, needed


def test_importing_recipes_run_as_written(tmp_path, monkeypatch, capsys, built_fmus):
    pytest.importorskip("libcosimpy", reason="libcosimpy (test extra) is not installed")
    monkeypatch.chdir(tmp_path)
    from wmr_cosim.build import default_fmu_dir

    (tmp_path / "fmus").symlink_to(default_fmu_dir())  # the page names fmus/ as built
    assert cli_main(["export-ssp", str(ROOT / "scenarios" / "paper_fig4.toml"), "-o",
                     "fig4.ssp"]) == 0  # fmt: skip
    capsys.readouterr()
    ecos_unusable = None  # the Ecos recipe needs ecospy's native library (libtbb.so.12)
    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as exc:
        ecos_unusable = f"ecospy cannot be used here ({exc}); the Ecos recipe was not run"
    ran_ecos = False
    blocks = []
    for k, block in enumerate(python_blocks(PAGE.read_text())):
        if "ecospy" in block:
            if ecos_unusable:
                continue
            ran_ecos = True
        blocks.append((f"{PAGE.name}, python block {k + 1}", block))
    driver = (
        "import json, os, sys\n"
        "for name, block in json.loads(sys.argv[1]):\n"
        "    exec(compile(block, name, 'exec'), {})\n"
        "sys.stdout.flush()\n"
        "os._exit(0)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", driver, json.dumps(blocks)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout
    found = re.findall(r"x = (\S+) m, y = (\S+) m", out)  # libcosim's, then Ecos's
    assert len(found) == 1 + ran_ecos
    for x, y in found:
        # Fig. 4 at 3 s: ~0.5 m along, e_y decaying from its 78 mm peak
        assert 0.3 < float(x) < 0.7 and abs(float(y)) < 0.05
    assert (tmp_path / "host" / "host.cfg").is_file()
    if ecos_unusable:
        pytest.skip(ecos_unusable)
