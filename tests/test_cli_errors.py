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


# ----------------------------------------------------------------------------- outputs against inputs

def _snapshot(d: Path) -> dict:
    return {p.relative_to(d): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture
def inputs(tmp_path):
    """A PNG map, a scenario reading it, a ROS map with an image and a harm layer, a sweep with a map file."""
    Image.fromarray(np.full((8, 6), 40, np.uint8)).save(tmp_path / "inmap.png")
    (tmp_path / "s.toml").write_text('# a comment a rewrite would drop\n[map]\nfile = "inmap.png"\n')
    Image.fromarray(np.full((8, 6), 254, np.uint8)).save(tmp_path / "occ.png")
    np.save(tmp_path / "harm.npy", np.full((8, 6), 0.1))
    (tmp_path / "ros.yaml").write_text("image: occ.png\nharm: harm.npy\n" + GOOD_YAML)
    np.savetxt(tmp_path / "m.csv", np.full((8, 6), 0.1), delimiter=",")
    (tmp_path / "sweep.toml").write_text('name = "t"\nseeds = [0]\nformations = ["column"]\nrobots = 2\n'
                                         '[[maps]]\nfile = "m.csv"\n')
    return tmp_path


OVERWRITES = [
    (["plan", "--map", "{d}/inmap.png", "--plot", "{d}/inmap.png"], "the map"),
    (["plan", "--map", "{d}/inmap.png", "--plot", "{d}/sub/../inmap.png"], "the map"),
    (["plan", "{d}/s.toml", "--plot", "{d}/inmap.png"], "the map"),
    (["plan", "{d}/s.toml", "--save-scenario", "{d}/s.toml"], "the scenario file"),
    (["plan", "--map", "{d}/ros.yaml", "--plot", "{d}/occ.png"], "the map's image"),
    (["plan", "--map", "{d}/ros.yaml", "--formation", "line", "--robots", "2", "--save-scenario", "{d}/x.toml",
      "--plot", "{d}/occ.png"], "the map's image"),
    (["compare", "--map", "{d}/inmap.png", "--plot", "{d}/inmap.png"], "the map"),
    (["simulate", "--map", "{d}/m.csv", "--world", "{d}/m.csv"], "the map"),
    (["simulate", "{d}/s.toml", "--world", "{d}/s.toml"], "the scenario file"),
    (["experiment", "{d}/sweep.toml", "--db", "{d}/m.csv"], "the sweep's map"),
    (["experiment", "{d}/sweep.toml", "--db", "{d}/sweep.toml"], "the sweep configuration"),
]


@pytest.mark.parametrize("argv, what", OVERWRITES, ids=[" ".join(a).replace("{d}/", "") for a, _ in OVERWRITES])
def test_no_output_may_name_an_input(inputs, capsys, argv, what):
    (inputs / "sub").mkdir()
    before = _snapshot(inputs)
    code = main([a.replace("{d}", str(inputs)) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("sraf: error: ") and "Traceback" not in err
    assert f"would overwrite {what}" in err, err
    assert _snapshot(inputs) == before  # every input byte-identical, nothing new


def test_harm_layer_is_an_input(inputs, capsys):
    Image.fromarray(np.full((8, 6), 20, np.uint8)).save(inputs / "harm.png")
    (inputs / "ros.yaml").write_text("image: occ.png\nharm: harm.png\n" + GOOD_YAML)
    before = _snapshot(inputs)
    assert main(["plan", "--map", str(inputs / "ros.yaml"), "--plot", str(inputs / "harm.png")]) == 2
    assert "would overwrite the map's harm layer" in capsys.readouterr().err
    assert _snapshot(inputs) == before


def test_report_out_may_not_overwrite_its_database(inputs, capsys):
    db = inputs / "rep" / "summary.csv"
    db.parent.mkdir()
    db.write_bytes(b"not really a database")
    before = _snapshot(inputs)
    assert main(["experiment", "--report", str(db), "--out", str(db.parent)]) == 2
    assert "would overwrite the database" in capsys.readouterr().err
    assert _snapshot(inputs) == before


def test_every_output_is_checked_before_planning(inputs, capsys, monkeypatch):
    """An unwritable directory of one output is refused before the plan and before any other output."""
    (inputs / "ro").mkdir()
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p).name != "ro" and real_access(p, mode, **kw))

    def no_planning(*a, **k):
        raise AssertionError("planned before checking the outputs")

    monkeypatch.setattr("sraf.cli.plan.solve_scenario", no_planning)
    before = _snapshot(inputs)
    code = main(["plan", "--map", str(inputs / "m.csv"), "--animate", str(inputs / "ok.gif"),
                 "--plot", str(inputs / "ro" / "plan.png")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert f"--plot {inputs / 'ro' / 'plan.png'}" in err and "is not writable" in err
    assert _snapshot(inputs) == before and not (inputs / "ok.gif").exists()


def test_two_outputs_of_simulate_naming_one_file(inputs, capsys):
    out = inputs / "same.gif"
    assert main(["simulate", "--map", str(inputs / "m.csv"), "--gif", str(out), "--world", str(out)]) == 2
    assert "--gif and --world both name" in capsys.readouterr().err and not out.exists()


def test_a_failed_write_names_the_users_path_not_a_temporary_file(inputs, capsys, monkeypatch):
    import sraf.plot.plans

    def full_disk(result, tmap, path, **kw):
        from sraf.files import atomic_write

        def write(tmp):
            raise OSError(28, "No space left on device", str(tmp))
        atomic_write(path, write)

    monkeypatch.setattr(sraf.plot.plans, "save_plan_figure", full_disk)
    target = inputs / "plan.png"
    assert main(["plan", "--map", str(inputs / "m.csv"), "--plot", str(target)]) == 2
    err = capsys.readouterr().err
    assert err == f"sraf: error: {target}: No space left on device\n"
    assert not [n for n in os.listdir(inputs) if n.startswith(".")]


def test_the_outputs_already_written_are_removed_when_a_later_one_fails(inputs, capsys, monkeypatch):
    import sraf.formats.rosbag

    def broken_bag(result, tmap, path, **kw):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(sraf.formats.rosbag, "write_bag", broken_bag)
    pytest.importorskip("rosbags")
    assert main(["plan", "--map", str(inputs / "m.csv"), "--plot", str(inputs / "p.png"),
                 "--bag", str(inputs / "bag")]) == 2
    assert "No space left" in capsys.readouterr().err
    assert not (inputs / "p.png").exists() and not (inputs / "bag").exists()


# ----------------------------------------------------------------------------- signals and memory

def test_sigterm_during_a_write_leaves_no_temporary_file(inputs, capsys, monkeypatch):
    import signal
    import time

    import sraf.plot.plans
    from sraf.files import atomic_write

    def killed_midway(result, tmap, path, **kw):
        def write(tmp):
            tmp.write_bytes(b"GIF89a partial")
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(30)  # the handler raises before this ends
        atomic_write(path, write)

    monkeypatch.setattr(sraf.plot.plans, "animate_plan", killed_midway)
    before = signal.getsignal(signal.SIGTERM)
    t0 = time.monotonic()
    code = main(["plan", "--map", str(inputs / "m.csv"), "--animate", str(inputs / "team.gif"), "-q"])
    assert code == 143 and capsys.readouterr().err == "sraf: terminated\n"
    assert time.monotonic() - t0 < 20
    assert not (inputs / "team.gif").exists() and not [n for n in os.listdir(inputs) if n.startswith(".")]
    assert signal.getsignal(signal.SIGTERM) is before  # main() puts the previous handler back


def test_sigterm_in_a_real_process_exits_143(inputs):
    import signal
    import time

    code = ("import os, signal, time, sraf.search.planner as p\n"
            "def slow(*a, **k):\n"
            "    print('planning', flush=True); time.sleep(60)\n"
            "p.run_plan = slow\n"
            "import sraf.formats.scenario as s; s.run_plan = slow\n"
            "from sraf.cli import main\n"
            f"raise SystemExit(main(['plan', '--map', {str(inputs / 'm.csv')!r}, '-q']))\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "planning\n"
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and err == "sraf: terminated\n" and time.monotonic() - t0 < 30


def test_out_of_memory_is_one_line(inputs, capsys, monkeypatch):
    def huge(*a, **k):
        raise MemoryError("Unable to allocate 19.4 GiB for an array with shape (8, 5000, 5000, 26)")

    monkeypatch.setattr("sraf.cli.plan.solve_scenario", huge)
    assert main(["plan", "--map", str(inputs / "m.csv"), "--plot", str(inputs / "p.png")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sraf: error: out of memory: Unable to allocate 19.4 GiB") and err.count("\n") == 1
    assert not (inputs / "p.png").exists()


def test_a_bag_interrupted_midway_is_removed(inputs, capsys, monkeypatch):
    pytest.importorskip("rosbags")
    import sraf.formats.rosbag

    def half_bag(result, tmap, path, **kw):
        Path(path).mkdir()
        (Path(path) / "metadata.yaml").write_text("partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(sraf.formats.rosbag, "write_bag", half_bag)
    assert main(["plan", "--map", str(inputs / "m.csv"), "--bag", str(inputs / "bag")]) == 130
    assert not (inputs / "bag").exists()
