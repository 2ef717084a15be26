"""Bad input through ``sraf plan``: one line on stderr naming the culprit, exit code 2, no traceback, no file."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sraf.cli import main

GOOD_YAML = "resolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n"


@pytest.fixture
def d(tmp_path):
    """A directory of good and bad inputs."""
    harm = np.full((8, 6), 0.1)
    np.savetxt(tmp_path / "good.csv", harm, delimiter=",")
    wall = harm.copy()
    np.savetxt(tmp_path / "wall.csv", wall, delimiter=",")
    files = {
        "empty.csv": "",
        "ragged.csv": "0.1,0.2\n0.3\n",
        "nan.csv": "0.1,nan\n0.2,0.3\n",
        "big.csv": "0.1,1.5\n0.2,0.3\n",
        "neg.csv": "0.1,-0.5\n0.2,0.3\n",
        "words.csv": "0.1,high\n0.2,0.3\n",
        "badpng.png": "not a png at all",
        "nokey.yaml": "image: occ.pgm\nresolution: 0.1\n",
        "badmode.yaml": "image: occ.pgm\nmode: fancy\n" + GOOD_YAML,
        "noimage.yaml": "image: missing.pgm\n" + GOOD_YAML,
        "map.txt": "0.1\n",
        "unknown_key.toml": '[map]\nshape = [5, 5]\n[criteria]\nteam = "tspr"\nspeed = 3\n',
        "bad_type.toml": '[map]\nshape = [5, 5]\n[formation]\nrobots = "three"\n',
        "bad_toml.toml": '[map\nshape = [5, 5]\n',
        "no_map.toml": '[formation]\nname = "line"\n',
        "missing_file.toml": '[map]\nfile = "gone.csv"\n',
        "two_maps.toml": '[map]\nshape = [5, 5]\ngenerator = "paper"\n',
        "bad_threat.toml": '[map]\nshape = [5, 5]\n[[threats]]\nposition = [1, 1]\nrange = -2\n',
        "no_path.toml": '[map]\nshape = [8, 6]\nobstacles = [[3, 0, 3, 5]]\n',
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "colour.png").unlink(missing_ok=True)
    Image.fromarray(np.dstack([np.zeros((3, 3), np.uint8), np.full((3, 3), 99, np.uint8),
                               np.zeros((3, 3), np.uint8)])).save(tmp_path / "colour.png")
    (tmp_path / "occ.pgm").write_bytes(b"P5\n6 8\n255\n" + bytes([254]) * 48)
    (tmp_path / "adir.csv").mkdir()
    np.save(tmp_path / "pickled.npy", np.array([[{"a": 1}]], dtype=object), allow_pickle=True)
    return tmp_path


GOOD = ["--map", "{d}/good.csv"]

# (argv with {d} for the directory, fragments the one stderr line must contain)
CASES = [
    # map files
    (["--map", "{d}/missing.csv"], ["missing.csv", "no such map file"]),
    (["--map", "{d}/adir.csv"], ["adir.csv", "is a directory"]),
    (["--map", "{d}/empty.csv"], ["empty.csv", "empty"]),
    (["--map", "{d}/ragged.csv"], ["ragged.csv", "line 2", "ragged"]),
    (["--map", "{d}/nan.csv"], ["nan.csv", "harm[0, 1] is nan"]),
    (["--map", "{d}/big.csv"], ["big.csv", "1.5 is outside [0, 1]"]),
    (["--map", "{d}/neg.csv"], ["neg.csv", "outside [0, 1]"]),
    (["--map", "{d}/words.csv"], ["words.csv", "line 1, column 2", "'high' is not a number"]),
    (["--map", "{d}/badpng.png"], ["badpng.png", "not a readable PNG"]),
    (["--map", "{d}/colour.png"], ["colour.png", "colour image"]),
    (["--map", "{d}/pickled.npy"], ["pickled.npy", "dtype object"]),
    (["--map", "{d}/map.txt"], ["map.txt", "unknown map format '.txt'"]),
    (["--map", "{d}/nokey.yaml"], ["nokey.yaml", "missing keys", "origin"]),
    (["--map", "{d}/badmode.yaml"], ["badmode.yaml", "'mode' 'fancy' is unknown"]),
    (["--map", "{d}/noimage.yaml"], ["noimage.yaml", "missing.pgm", "not found"]),
    # formations
    (GOOD + ["--formation", "0,0;5,5"], ["--formation '0,0;5,5'", "disconnected"]),
    (GOOD + ["--formation", "0,0;0,0"], ["--formation '0,0;0,0'", "share a cell"]),
    (GOOD + ["--formation", "diamond", "--robots", "3"], ["diamond", "exactly 4 robots"]),
    (GOOD + ["--formation", "blob"], ["--formation", "'blob' is unknown"]),
    (GOOD + ["--formation", "1,x;2,2"], ["--formation", "'1,x;2,2'"]),
    (GOOD + ["--formation", "line,diamond", "--robots", "3"], ["--formation 'diamond'", "exactly 4 robots"]),
    (GOOD + ["--formation", "line,blob"], ["--formation", "'blob' is unknown"]),
    (GOOD + ["--robots", "0"], ["--robots", "at least 1"]),
    (GOOD + ["--robots", "many"], ["--robots", "invalid int value: 'many'"]),
    (GOOD + ["--spacing", "0"], ["--spacing", "at least 1"]),
    (GOOD + ["--start=-1,2"], ["--start cell [-1, 2] has a negative row or column"]),
    # criteria and options
    (GOOD + ["--team", "best"], ["--team", "team criterion 'best' is unknown"]),
    (GOOD + ["--path", "shortest"], ["--path", "path criterion 'shortest' is unknown"]),
    (GOOD + ["--model", "quantum"], ["--model", "model 'quantum' is unknown"]),
    (GOOD + ["--rotation-step", "7"], ["--rotation-step 7", "does not divide 360"]),
    (GOOD + ["--connectivity", "5"], ["--connectivity", "invalid choice: 5"]),
    # start and goal
    (GOOD + ["--start", "20,2"], ["start cell (20, 2)", "off the 8x6 map"]),
    (GOOD + ["--goal", "0,99"], ["goal cell (0, 99)", "off the 8x6 map"]),
    (GOOD + ["--start", "somewhere"], ["--start", "'somewhere'", "side"]),
    (GOOD + ["--start", "7,3"], ["start (7, 3) is invalid", "robot 1", "off the 8x6 map"]),
    (GOOD + ["--formation", "line", "--robots", "7", "--start", "left"], ["start side 'left'", "fits nowhere"]),
    # no path
    (["{d}/no_path.toml"], ["no path", "unreachable"]),
    # scenario files
    (["{d}/unknown_key.toml"], ["unknown_key.toml", "[criteria]", "unknown key 'speed'"]),
    (["{d}/bad_type.toml"], ["bad_type.toml", "formation.robots must be an integer", "'three'"]),
    (["{d}/bad_toml.toml"], ["bad_toml.toml", "invalid TOML"]),
    (["{d}/no_map.toml"], ["no_map.toml", "no map", "[map]"]),
    (["{d}/missing_file.toml"], ["gone.csv", "no such map file"]),
    (["{d}/two_maps.toml"], ["two_maps.toml", "exactly one of file, generator, shape"]),
    (["{d}/bad_threat.toml"], ["bad_threat.toml", "threats[0]", "range"]),
    (["{d}/absent.toml"], ["absent.toml", "no such scenario file"]),
    (["{d}/good.csv"], ["looks like a map file", "--map"]),
    # the command line itself
    ([], ["no map", "--map"]),
    (GOOD + ["--frobnicate"], ["unrecognized arguments: --frobnicate"]),
    (GOOD + ["--save-scenario", "{d}/out.json"], ["--save-scenario", "must end in .toml"]),
]


def _argv(case, d):
    return ["plan"] + [a.replace("{d}", str(d)) for a in case]


@pytest.mark.parametrize("case, fragments", CASES, ids=[" ".join(c[0]).replace("{d}/", "") or "(none)" for c in CASES])
def test_bad_input_is_one_line_exit_2(d, capsys, case, fragments):
    before = sorted(os.listdir(d))
    code = main(_argv(case, d) + ["--save-scenario", str(d / "saved.toml")])
    out, err = capsys.readouterr()
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("sraf: error: "), err
    assert "Traceback" not in err and out == ""
    for f in fragments:
        assert f in err, (f, err)
    assert sorted(os.listdir(d)) == before  # no partial output, no temporary files


def test_failed_plan_leaves_no_output_files(d, capsys):
    outs = [d / "plan.png", d / "s.toml"]
    code = main(["plan", str(d / "no_path.toml"), "--plot", str(outs[0]), "--save-scenario", str(outs[1])])
    assert code == 2 and "no path" in capsys.readouterr().err
    assert not any(p.exists() for p in outs)
    assert not [n for n in os.listdir(d) if n.startswith(".")]


def test_the_good_inputs_of_the_table_work(d, capsys):
    # the table's failures are caused by the bad part, not by the fixture
    assert main(["plan"] + [a.replace("{d}", str(d)) for a in GOOD]) == 0
    assert main(["plan", "--map", str(d / "good.csv"), "--formation", "diamond", "--robots", "4"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("case, fragments", [
    (["--map", "{d}/ragged.csv"], ["ragged.csv", "ragged"]),
    (["{d}/unknown_key.toml"], ["unknown key 'speed'"]),
    (GOOD + ["--formation", "0,0;0,0"], ["share a cell"]),
    (["{d}/no_path.toml"], ["no path"]),
])
def test_bad_input_in_a_real_process(d, case, fragments):
    proc = subprocess.run([sys.executable, "-m", "sraf.cli"] + _argv(case, d), capture_output=True, text=True,
                          timeout=300, cwd=Path(__file__).parent)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert all(f in proc.stderr for f in fragments), proc.stderr
    assert proc.stdout == ""
