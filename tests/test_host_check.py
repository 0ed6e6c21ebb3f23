"""``wmr-cosim host-env --check``: the machine against what the FMU binaries need (issue 19).

The symbol versions are read from the ELF files by wmr_cosim.host_check; they are checked here
against ``objdump -T`` (binutils), an independent reader, and a doctored binary that needs a
glibc no machine has must be reported.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from wmr_cosim.build.host_check import (
    check_host,
    elf_defined_versions,
    elf_needed_versions,
    format_findings,
)
from wmr_cosim.cli import main as cli_main

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="ELF binaries: Linux only")


@pytest.fixture(scope="module")
def plant_binary(built_fmus, tmp_path_factory) -> tuple[Path, bytes]:
    fmu = built_fmus["TricyclePlant"]
    with zipfile.ZipFile(fmu) as zf:
        (name,) = [n for n in zf.namelist() if n.startswith("binaries/linux64/")]
        data = zf.read(name)
    path = tmp_path_factory.mktemp("elf") / Path(name).name
    path.write_bytes(data)
    return path, data


def test_needed_versions_agree_with_objdump(plant_binary):
    objdump = shutil.which("objdump")
    if objdump is None:
        pytest.skip("objdump (binutils) is not installed")
    path, data = plant_binary
    text = subprocess.run([objdump, "-T", str(path)], capture_output=True, text=True).stdout
    theirs = set(re.findall(r"\b(GLIBC_[\d.]+|GLIBCXX_[\d.]+|CXXABI_[\d.]+)\b", text))
    needed = elf_needed_versions(data)
    ours = set().union(*needed.values())
    assert theirs and theirs <= ours
    assert "GLIBC_2.32" in needed["libc.so.6"]  # pythonfmu 0.7's binary (fmi-facts.md)
    assert "GLIBCXX_3.4.30" in needed["libstdc++.so.6"]


def test_defined_versions_include_the_running_glibc():
    from wmr_cosim.build.host_check import _find_library

    glibc = os.confstr("CS_GNU_LIBC_VERSION")  # "glibc 2.36", from the C library itself
    libc = _find_library("c")
    assert libc is not None
    assert "GLIBC_" + glibc.split()[1] in elf_defined_versions(libc.read_bytes())


def test_this_machine_passes_and_a_binary_needing_a_future_glibc_does_not(
    plant_binary, built_fmus, tmp_path
):
    findings = check_host([built_fmus["TricyclePlant"]])
    assert all(f.ok for f in findings), format_findings(findings)
    assert {f.what.split(" (")[0] for f in findings} >= {
        "Python >= 3.10",
        "Python as a shared library",
        "NumPy importable by that Python",
        "libc.so.6 with GLIBC_2.32",
        "libstdc++.so.6 with GLIBCXX_3.4.30",
    }
    # the same binary, its GLIBC_2.32 requirement renamed GLIBC_9.99 (same length)
    _path, data = plant_binary
    assert b"GLIBC_2.32\0" in data
    doctored = tmp_path / "Future.fmu"
    with zipfile.ZipFile(built_fmus["TricyclePlant"]) as src, zipfile.ZipFile(doctored, "w") as dst:
        for name in src.namelist():
            body = src.read(name)
            if name.startswith("binaries/linux64/"):
                body = body.replace(b"GLIBC_2.32\0", b"GLIBC_9.99\0")
            dst.writestr(name, body)
    bad = [f for f in check_host([doctored]) if not f.ok]
    assert [f.what for f in bad] == ["libc.so.6 with GLIBC_9.99 (needed by the FMU binaries)"]
    assert "the FMUs need a newer libc.so.6" in bad[0].detail


def test_check_command_exit_status(built_fmus, tmp_path, capsys):
    assert cli_main(["host-env", "--check", str(built_fmus["TricyclePlant"])]) == 0
    out = capsys.readouterr().out
    assert "PROBLEM" not in out and "GLIBCXX_3.4.30" in out
    no_binary = tmp_path / "Empty.fmu"
    with zipfile.ZipFile(no_binary, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription/>")
    assert cli_main(["host-env", "--check", str(no_binary)]) == 2
    assert "PROBLEM" in capsys.readouterr().out
