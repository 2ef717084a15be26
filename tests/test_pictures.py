"""The committed pictures show today's plans: each is made by docs/pictures/make.py, which records what it shows.

``docs/pictures/manifest.json`` holds, for every picture, the command that makes
it and what it shows (the plans' poses and objectives, the numbers of a chart).
Each is computed again here, by the script's own recipe, and compared: a change
to the planner that changes a plan fails here until the pictures are made again
(``python docs/pictures/make.py``).  Pixels are not compared (fonts and
matplotlib versions move them); what the picture shows is.
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
MAKE = ROOT / "docs" / "pictures" / "make.py"
MANIFEST = json.loads((ROOT / "docs" / "pictures" / "manifest.json").read_text(encoding="utf-8"))


def _load_make():
    spec = importlib.util.spec_from_file_location("sraf_pictures_make", MAKE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


make = _load_make()
BY_PATH = {p.path: p for p in make.PICTURES}


def _committed() -> set[str]:
    """Every picture git tracks (or, outside a git checkout, every PNG/GIF/SVG under examples/ and docs/)."""
    try:
        out = subprocess.run(["git", "ls-files", "*.png", "*.gif", "*.svg"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout
        files = {line for line in out.splitlines() if line}
        if files:
            return files
    except (OSError, subprocess.CalledProcessError):
        pass
    return {str(p.relative_to(ROOT)) for d in ("examples", "docs") for ext in ("png", "gif", "svg")
            for p in (ROOT / d).rglob(f"*.{ext}")}


def test_every_committed_picture_is_made_by_the_script_and_in_the_manifest():
    assert _committed() == set(BY_PATH) == set(MANIFEST)
    for path, entry in MANIFEST.items():
        assert entry["made_by"] == BY_PATH[path].made_by
        assert (ROOT / path).is_file()


def test_the_readme_runs_the_commands_that_make_its_pictures():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for path, entry in MANIFEST.items():
        if path.startswith("examples/") and entry["made_by"].startswith("sraf "):
            assert entry["made_by"] in readme, entry["made_by"]
            assert f"]({path})" in readme, path


def _same(recorded, now, where: str) -> None:
    """Poses and steps exactly; numbers to 1e-9 (a sum in another order), ``-inf`` as itself."""
    if isinstance(recorded, dict):
        assert set(recorded) == set(now), where
        for k in recorded:
            _same(recorded[k], now[k], f"{where}/{k}")
    elif isinstance(recorded, list):
        assert len(recorded) == len(now), where
        for i, (a, b) in enumerate(zip(recorded, now)):
            _same(a, b, f"{where}[{i}]")
    elif recorded is None or isinstance(recorded, bool):
        assert now == recorded, where
    elif isinstance(recorded, int) and isinstance(now, int):
        assert now == recorded, where
    else:
        a, b = float(recorded), float(now)
        if math.isinf(a) or math.isinf(b):
            assert a == b, where
        else:
            assert b == pytest.approx(a, rel=1e-9, abs=1e-12), where


@pytest.mark.parametrize("path", sorted(MANIFEST))
def test_each_picture_shows_todays_plans(path, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # whatever the recipe writes on the side stays out of the repository
    entry = MANIFEST[path]
    now = json.loads(json.dumps(BY_PATH[path].shows(), allow_nan=False))  # as the manifest stores it
    recorded = {k: v for k, v in entry.items() if k != "made_by"}
    assert recorded, path
    _same(recorded, now, path)


def test_the_manifest_catches_a_plan_that_changed():
    """What the comparison above rests on: another route, or another objective, is not today's."""
    entry = MANIFEST["examples/corridor.png"]["plans"]["plan"]
    other = {**entry, "poses": [list(p) for p in entry["poses"]]}
    other["poses"][3][2] += 1
    with pytest.raises(AssertionError):
        _same(entry, other, "corridor")
    with pytest.raises(AssertionError):
        _same(entry, {**entry, "log_objective": entry["log_objective"] * (1 + 1e-6)}, "corridor")


def test_field_png_is_field_csv():
    from sraf.formats.mapfiles import load_map
    png, csv = load_map(ROOT / "examples" / "field.png").harm, load_map(ROOT / "examples" / "field.csv").harm
    assert png.shape == csv.shape and np.abs(png - csv).max() <= 0.5 / 65535 + 1e-12
