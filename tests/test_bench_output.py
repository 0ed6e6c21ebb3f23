"""Benchmarks write outside the tracked bench/results/ unless told to (issue 19)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parent.parent / "bench"


def _common():
    spec = importlib.util.spec_from_file_location("bench_common_under_test", BENCH / "common.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def test_benchmark_results_go_to_an_ignored_folder_by_default(monkeypatch, tmp_path):
    common = _common()
    monkeypatch.delenv(common.RESULTS_ENV, raising=False)
    assert common.results_dir() == BENCH / "_results"
    assert common.results_dir() != BENCH / "results"
    monkeypatch.setenv(common.RESULTS_ENV, str(tmp_path))
    written = common.write_json("probe", {"value": 1})
    assert written == tmp_path / "probe.json"
    assert '"value": 1' in written.read_text()
