"""The benchmark cases give correct answers (their timing is in bench/, not here)."""

import importlib.util
from pathlib import Path

import pytest

spec = importlib.util.spec_from_file_location("bench_run", Path(__file__).parent.parent / "bench" / "run.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)


@pytest.mark.parametrize("case", ["B1", "B2", "B3", "B4"])
def test_benchmark_case_agrees_with_its_competitor(case):
    row = bench.CASES[case](bench.QUICK[case], 1)
    assert row["agree"], row["detail"]
    assert row["sraf_s"] > 0 and (row["other_s"] is None or row["other_s"] > 0)
