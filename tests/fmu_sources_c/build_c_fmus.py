"""Compile the C test FMUs of this folder with gcc (against fmpy's FMI headers where used).

Used by ``tests/test_fmi3_me.py`` and ``bench/bench_fmi3.py``.
"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import fmpy

SOURCES_C = Path(__file__).resolve().parent


def build_fmi2_oscillator(dest: Path) -> Path:
    """Compile tests/fmu_sources_c/tst2_oscillator.c into an FMI 2.0 ME FMU."""
    include = Path(fmpy.__file__).parent / "c-code"
    library = dest / "tst2_oscillator.so"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-O2", "-I", str(include), "-o", str(library),
         str(SOURCES_C / "tst2_oscillator.c")],
        check=True,
    )  # fmt: skip
    fmu = dest / "Tst2Oscillator.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(SOURCES_C / "tst2_oscillator.xml", "modelDescription.xml")
        archive.write(library, f"binaries/{fmpy.platform}/tst2_oscillator.so")
    return fmu


def build_fmi3_typed(dest: Path) -> Path:
    """Compile tests/fmu_sources_c/tst3_typed.c into an FMI 3.0 CS FMU.

    fmpy binds every fmi3* function it knows when it loads a library, so the functions the
    source does not define are compiled in as stubs that return fmi3Error.
    """

    from fmpy.fmi3 import FMU3Slave

    source = SOURCES_C / "tst3_typed.c"
    defined = set(re.findall(r"\b(fmi3\w+)\s*\(", source.read_text()))
    stubs = dest / "tst3_stubs.c"
    stubs.write_text(
        "".join(
            f"int {name}(void) {{ return 3; }}\n"
            for name in sorted(dir(FMU3Slave))
            if name.startswith("fmi3") and name not in defined
        )
    )
    library = dest / "tst3_typed.so"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-O2", "-o", str(library), str(source), str(stubs)],
        check=True,
    )
    fmu = dest / "Tst3Typed.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(SOURCES_C / "tst3_typed.xml", "modelDescription.xml")
        archive.write(library, f"binaries/{fmpy.platform_tuple}/tst3_typed.so")
    return fmu
