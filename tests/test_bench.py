"""The benchmark cases give correct answers (their timing is in bench/, not here)."""

import importlib.util
from pathlib import Path

import pytest

import reference as R

spec = importlib.util.spec_from_file_location("bench_run", Path(__file__).parent.parent / "bench" / "run.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)


@pytest.mark.parametrize("case", ["B1", "B1b", "B1z", "B2", "B4", "B8", "B9", "B9b", "B9c", "B10", "B11", "B14"])
def test_benchmark_case_agrees_with_its_competitor(case):
    row = bench.CASES[case](bench.QUICK[case], 1)
    assert row["case"] == case
    assert row["agree"], row["detail"]


def test_scaling_case_plans_the_lattice_it_reports():
    # B3 has no competitor (its "agree" is always true): check it planned the B2 settings on the large map,
    # whose lattice is every kept 45-degree layer of the 5-robot wedge at every anchor
    _, large = bench.QUICK["B3"]
    row = bench.CASES["B3"](bench.QUICK["B3"], 1)
    layers = R.layers(R.builtin_offsets("wedge", 5), 45)
    assert row["detail"].startswith(f"{len(layers) * large * large:,} poses, ")
