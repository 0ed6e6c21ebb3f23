"""The build: FMUs carry a source stamp and are rebuilt only when their sources change."""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree as ET

from wmr_cosim import build

PYTHON_EDITIONS = [("python", "2.0"), ("python", "3.0")]


def test_build_is_incremental(tmp_path):
    # the Python editions: FMI 2.0 (pythonfmu) and FMI 3.0 (pythonfmu3); the native ones are
    # tested in test_native.py
    first = build.build(["PathController"], dest=tmp_path, log=None, editions=PYTHON_EDITIONS)
    assert [r.rebuilt for r in first] == [True, True]
    assert [r.path for r in first] == [
        build.fmu_path("PathController", tmp_path),
        build.fmu_path("PathController", tmp_path, "python", "3.0"),
    ]
    assert first[1].path == tmp_path / "fmi3" / "PathController.fmu"
    second = build.build(["PathController"], dest=tmp_path, log=None, editions=PYTHON_EDITIONS)
    assert [r.rebuilt for r in second] == [False, False]
    assert not build.is_stale("PathController", tmp_path)


def test_changed_stamp_means_stale(tmp_path):
    build.build(["PathController"], dest=tmp_path, log=None, editions=PYTHON_EDITIONS)
    path = build.fmu_path("PathController", tmp_path)
    with zipfile.ZipFile(path) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    entries[build.BUILD_INFO] = b'{"source_hash": "something else"}'
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    assert build.is_stale("PathController", tmp_path)
    again = build.build(["PathController"], dest=tmp_path, log=None, editions=PYTHON_EDITIONS)
    assert [r.rebuilt for r in again] == [True, False]  # only the edition whose stamp changed


def test_model_description_carries_units_and_dependencies(built_fmus):
    from wmr_components.motor_control.slave import PORTS

    with zipfile.ZipFile(built_fmus["MotorControl"]) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    names = [sv.get("name") for sv in root.iter("ScalarVariable")]
    units = {u.get("name") for u in root.iter("Unit")}
    for sv in root.iter("ScalarVariable"):
        real = sv.find("Real")
        if real is not None and real.get("unit"):
            assert real.get("unit") in units
    outputs = {
        names[int(u.get("index")) - 1]: u.get("dependencies")
        for u in root.find("ModelStructure/Outputs")
    }
    for port in PORTS:
        if port.causality == "output":
            declared = {names[int(i) - 1] for i in outputs[port.name].split()}
            assert declared == set(port.depends_on), port.name


def test_without_a_c_compiler_the_build_says_so_in_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    lines: list[str] = []
    reports = build.build(["MotorControl"], dest=tmp_path, log=lines.append,
                          editions=[("native", "2.0"), ("native", "3.0")])  # fmt: skip
    assert reports == []
    assert len(lines) == 1 and "no C compiler found" in lines[0]  # one line for both
    assert not (tmp_path / "native").exists()
