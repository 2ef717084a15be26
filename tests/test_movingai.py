"""MovingAI grid benchmark files: ``.map`` as a map format, ``.scen`` pairs as a sweep axis (issue 21, item 4).

The real maps against an independent reference are in tests/test_movingai_reference.py.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sraf
from sraf import memory
from sraf.cli import main
from sraf.errors import MapError
from sraf.experiments import ConfigError, load_config, parse_config, read_runs, run_sweep
from sraf.formats.mapfiles import MAP_SUFFIXES, load_map, save_map
from sraf.formats.movingai import read_scen, write_scen

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "movingai" / "den201d-small.map"


def write(tmp_path, text, name="m.map") -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def one_line_error(capsys, argv) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


# ----------------------------------------------------------------------------- .map


def test_every_character_class_and_line_end(tmp_path):
    # the classes of docs/model.md §6 (docs/maps.md): . G S passable, @ O T W obstacles; letters case-blind as HOG2 reads them
    p = write(tmp_path, "type octile\r\nheight 2\r\nwidth 7\r\nmap\r\n.GS@OTW\r\ngsotw.G\r\n\r\n\n")
    m = load_map(p)
    assert m.shape == (2, 7) and not m.harm.any()
    assert m.obstacles.astype(int).tolist() == [[0, 0, 0, 1, 1, 1, 1], [0, 0, 1, 1, 1, 0, 0]]
    assert m.meta == {"format": "movingai", "type": "octile"} and m.name == str(p)


def test_a_byte_order_mark_is_ignored(tmp_path):
    assert load_map(write(tmp_path, b"\xef\xbb\xbftype octile\nheight 1\nwidth 1\nmap\n@\n")).obstacles.tolist() == [[True]]
    p = write(tmp_path, b"\xef\xbb\xbfversion 1\n0\tm.map\t1\t1\t0\t0\t0\t0\t0\n", "m.scen")
    assert read_scen(p)[0].goal == (0, 0)


def test_header_may_give_width_before_height(tmp_path):
    m = load_map(write(tmp_path, "type octile\nwidth 3\nheight 1\nmap\n.@.\n"))
    assert m.obstacles.tolist() == [[False, True, False]]


def test_octile_corner_maps_are_read_as_hog2_reads_them(tmp_path):
    # 3 x 4 corners (heights) -> 2 x 3 tiles; the cells of the last row and column stand on no tile
    p = write(tmp_path, "type octile-corner\nheight 3\nwidth 4\nmap\n2222\n2345\n1111\n"
                        "GTgO\nsWGO\nOOOO\n")
    m = load_map(p)
    assert m.shape == (2, 3) and m.meta["type"] == "octile-corner"
    assert m.obstacles.tolist() == [[False, True, False], [False, True, False]]


def test_a_map_without_obstacles_has_none(tmp_path):
    assert load_map(write(tmp_path, "type octile\nheight 1\nwidth 2\nmap\n..\n")).obstacles is None


def test_the_example_map_is_the_benchmark_file_with_its_licence():
    m = load_map(EXAMPLE)
    assert m.shape == (15, 25) and int(m.free.sum()) == 139
    assert "MIT License" in (ROOT / "examples" / "movingai" / "LICENSE-HOG2.txt").read_text()


H = "type octile\nheight 2\nwidth 3\nmap\n"


@pytest.mark.parametrize("text, fragment", [
    ("", "the file is empty (a MovingAI map starts with 'type octile')"),
    ("hello\n", "line 1: expected 'type octile', got 'hello'; not a MovingAI map"),
    ("type hex\nheight 1\nwidth 1\nmap\n.\n", "line 1: map type 'hex' is unknown; sraf reads octile and octile-corner"),
    ("type octile\n", "the header ends at line 1; it needs 'height H' and 'width W', then 'map'"),
    ("type octile\nrows 2\nwidth 3\nmap\n", "line 2: expected 'height H' or 'width W', got 'rows 2'"),
    ("type octile\nheight 2\nheight 3\nmap\n", "line 3: expected 'width W', got 'height 3'"),
    ("type octile\nheight two\nwidth 3\nmap\n", "line 2: height 'two' is not a whole number"),
    ("type octile\nheight 0\nwidth 3\nmap\n", "line 2: height is 0; a map has at least one row and column"),
    ("type octile\nheight 2\nwidth 3\nmop\n...\n...\n", "line 4: expected 'map' (the end of the header), got 'mop'"),
    ("type octile\nheight 2\nwidth 3\n", "line 4: expected 'map' (the end of the header), got the end of the file"),
    (H + "....\n...\n", "line 5: a row of more than 3 cells; the header's width is 3"),
    (H + "...\n..\n\n", "line 6: a row of only 2 cells; the header's width is 3"),
    (H + "...\n", "the header declares 2 rows of 3 cells, but the file has only 4 bytes after it"),
    ("type octile\nheight 3\nwidth 1\nmap\n.\r\n.\r\n", "line 7: the file ends after 2 of the 3 rows the header's "
                                                         "height 3 declares"),
    (H + "...\n...\n...\n", "line 7: more rows than the 2 the header's height 2 declares"),
    (H + "...\n...\n\n\n  \n.\n", "line 10: more rows than the 2"),
    (H + "..x\n...\n", "line 5, column 3: unknown character 'x' (a MovingAI cell is one of . G S passable, "
                       "@ O T W obstacles)"),
    (H + "...\n.1.\n", "line 6, column 2: unknown character '1'"),
    (H + "...\n. .\n", "line 6, column 2: unknown character byte 0x20"),
    (H.encode() + b"...\n.\xc3\xa9\n", "line 6, column 2: unknown character byte 0xc3"),
    ("type octile-corner\nheight 2\nwidth 2\nmap\n12\n3x\n..\n..\n", "line 6, column 2: 'x' is not a corner height"),
    ("type octile-corner\nheight 1\nwidth 5\nmap\n11111\n.....\n", "an octile-corner map of 1x5 corners has no tile"),
    ("type octile" + "e" * 5000 + "\n", "line 1: longer than 4096 bytes; not a MovingAI map"),
])
def test_bad_map_files_are_one_line_errors(tmp_path, capsys, text, fragment):
    p = write(tmp_path, text)
    with pytest.raises(MapError) as exc:
        load_map(p)
    assert str(exc.value) == f"{p}: {fragment}" or str(exc.value).startswith(f"{p}: {fragment}")
    assert fragment in one_line_error(capsys, ["plan", "--map", str(p), "--robots", "1"])


def test_a_huge_declared_size_is_refused_without_reading_the_rows(tmp_path, monkeypatch):
    p = write(tmp_path, "type octile\nheight 1000000000\nwidth 1000000000\nmap\n" + "." * 100 + "\n")
    with pytest.raises(MapError, match="declares 1000000000 rows of 1000000000 cells, but the file has only 101 bytes"):
        load_map(p)
    # a file as long as its header says, on a machine without the memory: refused by the budget before a row
    # is read (the first row's bad cell is not what it says)
    p = write(tmp_path, "type octile\nheight 100\nwidth 100\nmap\n" + ("x" * 100 + "\n") * 100, "big.map")
    with pytest.raises(MapError, match="line 5, column 1: unknown character 'x'"):
        load_map(p)
    monkeypatch.setattr(memory, "available_memory", lambda: 10_000)
    with pytest.raises(MapError, match=r"big.map: the harm grid of a 100x100 map alone needs .* use a smaller map"):
        load_map(p)


def test_directories_and_missing_files(tmp_path, capsys):
    (tmp_path / "d.map").mkdir()
    assert one_line_error(capsys, ["plan", "--map", str(tmp_path / "d.map")]).endswith("is a directory, not a map file")
    assert one_line_error(capsys, ["plan", "--map", str(tmp_path / "no.map")]).endswith("no such map file")


def test_map_is_a_map_suffix_and_saves_its_obstacles(tmp_path):
    assert ".map" in MAP_SUFFIXES
    m = load_map(EXAMPLE)
    save_map(m, tmp_path / "copy.MAP")
    back = load_map(tmp_path / "copy.MAP")
    assert back.obstacles.tolist() == m.obstacles.tolist() and not back.harm.any()
    text = (tmp_path / "copy.MAP").read_text().splitlines()
    assert text[:4] == ["type octile", "height 15", "width 25", "map"] and set("".join(text[4:])) == {".", "@"}


def test_a_map_with_harm_is_not_saved_as_movingai(tmp_path):
    with pytest.raises(MapError, match="holds obstacles only and this map has harm > 0; save it as .yaml"):
        save_map(sraf.ThreatMap([[0.0, 0.5]]), tmp_path / "h.map")
    assert os.listdir(tmp_path) == []
    # harm under an obstacle is no harm a robot meets: saved
    save_map(sraf.ThreatMap([[0.0, 0.5]], obstacles=[[False, True]]), tmp_path / "o.map")
    assert load_map(tmp_path / "o.map").obstacles.tolist() == [[False, True]]


def test_cli_and_scenario_files_plan_on_a_map(tmp_path, capsys):
    assert main(["plan", "--map", str(EXAMPLE), "--robots", "1", "--start", "4,4", "--goal", "12,21", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["objective"] == 1.0 and out["cells"][0] == [[4, 4]] and out["cells"][-1] == [[12, 21]]
    scen = tmp_path / "s.toml"
    scen.write_text(f'[map]\nfile = "{EXAMPLE}"\n[formation]\nname = "column"\nrobots = 1\n'
                    '[plan]\nstart = [4, 4]\ngoal = [12, 21]\n')
    assert main(["plan", str(scen), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cells"] == out["cells"]


_ROW = st.text(alphabet=".GS@OTWgsotw", min_size=1, max_size=12)


@settings(max_examples=80, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(_ROW, min_size=1, max_size=8), tail=st.binary(max_size=60), h=st.integers(0, 10),
       w=st.integers(0, 14))
def test_fuzz_a_map_or_a_maperror(tmp_path, rows, tail, h, w):
    p = tmp_path / "f.map"
    p.write_bytes(f"type octile\nheight {h}\nwidth {w}\nmap\n".encode() + "\n".join(rows).encode() + tail)
    try:
        m = load_map(p)
    except MapError as exc:
        assert str(exc).startswith(str(p)) and "\n" not in str(exc)
        return
    assert m.shape == (h, w)
    cells = np.array([list(r) for r in p.read_text().splitlines()[4:4 + h]])
    assert m.free.tolist() == np.isin(np.char.upper(cells), list(".GS")).tolist()


# ----------------------------------------------------------------------------- .scen


V = "version 1\n"


def test_scen_pairs_x_is_the_column_and_y_the_row(tmp_path):
    p = write(tmp_path, V + "3\tmaps/dao/m.map\t25\t15\t10\t11\t8\t9\t2.82842712\n"
                            "0 m.map 25 15 1 2 3 4 5\n", "m.map.scen")
    a, b = read_scen(p)
    assert (a.row, a.line, a.bucket, a.map, a.width, a.height) == (0, 2, 3, "maps/dao/m.map", 25, 15)
    assert a.start == (11, 10) and a.goal == (9, 8) and a.optimal == 2.82842712
    assert b.start == (2, 1) and b.goal == (4, 3) and b.row == 1 and b.line == 3


def test_write_scen_reads_back(tmp_path):
    write_scen(tmp_path / "w.scen", "m.map", (15, 25), [((11, 10), (9, 8), 2 * math.sqrt(2)), ((0, 0), (0, 9), 9.0)])
    a, b = read_scen(tmp_path / "w.scen")
    assert (a.bucket, a.start, a.goal, a.optimal, a.width, a.height) == (0, (11, 10), (9, 8), 2 * math.sqrt(2), 25, 15)
    assert b.bucket == 2


@pytest.mark.parametrize("text, fragment", [
    ("", "the file is empty (a MovingAI .scen starts with 'version 1')"),
    ("0\tm.map\t3\t3\t0\t0\t1\t1\t1.4\n", "line 1: expected 'version 1', got"),
    ("version 2\n", "line 1: scenario version '2' is unknown; sraf reads version 1"),
    (V, "no start/goal pairs after the version line"),
    (V + "\n\n", "no start/goal pairs after the version line"),
    (V + "0\tm.map\t3\t3\t0\t0\t1\n", "line 2: 7 fields; a pair has 9"),
    (V + "x\tm.map\t3\t3\t0\t0\t1\t1\t1.4\n", "line 2: bucket 'x' is not a whole number"),
    (V + "-1\tm.map\t3\t3\t0\t0\t1\t1\t1.4\n", "line 2: bucket -1 is negative"),
    (V + "0\tm.map\t3\t0\t0\t0\t1\t1\t1.4\n", "line 2: the map is 3 wide and 0 high"),
    (V + "0\tm.map\t3\t3\t0\t0\t1\t1\t1.4\n0\tm.map\t3\t3\t3\t0\t1\t1\t1.4\n",
     "line 3: start (3, 0) is off the 3x3 map (x is the column in 0..2, y the row in 0..2)"),
    (V + "0\tm.map\t3\t3\t0\t0\t1\t-1\t1.4\n", "line 2: goal (1, -1) is off the 3x3 map"),
    (V + "0\tm.map\t3\t3\t0\t0\t1\t1\tfar\n", "line 2: optimal length 'far' is not a number"),
    (V + "0\tm.map\t3\t3\t0\t0\t1\t1\tnan\n", "line 2: optimal length nan must be a finite number >= 0"),
    (V + "0\t\t3\t3\t0\t0\t1\t1\t1\n", "line 2: the map name is empty"),
    (V + "0\t" + "m" * 5000 + "\n", "line 2: longer than 4096 bytes; not a MovingAI .scen file"),
])
def test_bad_scen_files_are_one_line_errors(tmp_path, text, fragment):
    p = write(tmp_path, text, "s.scen")
    with pytest.raises(MapError) as exc:
        read_scen(p)
    assert str(exc.value).startswith(f"{p}: {fragment}"), str(exc.value)


# ----------------------------------------------------------------------------- the sweep axis


def scen_cfg(tmp_path, **entry):
    (tmp_path / "den.map").write_bytes(EXAMPLE.read_bytes())
    (tmp_path / "den.map.scen").write_text((ROOT / "examples" / "movingai" / "den201d-small.map.scen").read_text()
                                           .replace("den201d-small.map", "maps/dao/den.map"))
    return {"robots": 1, "maps": [{"file": "den.map", "scen": "den.map.scen"} | entry]}


def test_each_pair_of_a_scen_is_a_run(tmp_path):
    sweep = parse_config(scen_cfg(tmp_path), base=tmp_path)
    pairs = read_scen(tmp_path / "den.map.scen")
    assert len(sweep.runs) == len(pairs) == 20
    for run, p in zip(sweep.runs, pairs):
        s = run.settings
        assert s["start"] == f"{p.start_y},{p.start_x}" and s["goal"] == f"{p.goal_y},{p.goal_x}"
        assert s["scen"] == {"file": "den.map.scen", "row": p.row, "bucket": p.bucket, "optimal": p.optimal}
        assert s["map"] == {"file": "den.map", "sha256": s["map"]["sha256"]}
    assert len({r.key for r in sweep.runs}) == 20


def test_a_map_without_scen_keeps_its_runs_and_keys(tmp_path):
    cfg = scen_cfg(tmp_path)
    plain = {"robots": 1, "maps": [{"file": "den.map"}], "start": "4,4", "goal": "12,21"}
    with_scen = {**plain, "maps": plain["maps"] + cfg["maps"]}
    a, b = parse_config(plain, base=tmp_path), parse_config(with_scen, base=tmp_path)
    assert [r.key for r in a.runs] == [r.key for r in b.runs[:1]] and len(b.runs) == 21
    assert "scen" not in a.runs[0].settings and a.runs[0].settings["start"] == "4,4"


@pytest.mark.parametrize("entry, rows", [
    ({"scen_rows": "0-4"}, [0, 1, 2, 3, 4]),
    ({"scen_rows": [7, "2-3", 19]}, [2, 3, 7, 19]),
    ({"scen_rows": 5}, [5]),
    ({"scen_buckets": [0]}, None),
    ({"scen_rows": "0-9", "scen_buckets": 3}, None),
])
def test_rows_and_buckets_select_pairs(tmp_path, entry, rows):
    sweep = parse_config(scen_cfg(tmp_path, **entry), base=tmp_path)
    pairs = read_scen(tmp_path / "den.map.scen")
    if rows is None:
        keep = set(range(10)) if "scen_rows" in entry else set(range(20))
        rows = [p.row for p in pairs if p.bucket in np.atleast_1d(entry["scen_buckets"]) and p.row in keep]
    assert [r.settings["scen"]["row"] for r in sweep.runs] == rows and rows


@pytest.mark.parametrize("entry, fragment", [
    ({"scen_rows": "3-1"}, "maps[0].scen_rows: range '3-1' ends before it starts"),
    ({"scen_rows": [20]}, "maps[0].scen_rows: row 20 is past the file's 20 pairs (rows 0..19)"),
    ({"scen_rows": "-1"}, "maps[0].scen_rows must be at least 0, got -1"),
    ({"scen_rows": ["a"]}, "maps[0].scen_rows must be an integer, got 'a'"),
    ({"scen_rows": []}, "maps[0].scen_rows: must not be empty"),
    ({"scen_buckets": [99]}, "maps[0].scen_buckets: no pair of"),
    ({"scen": "none.scen"}, "maps[0].scen: "),
    ({"scen_typo": 1}, "maps[0].scen_typo: unknown key for a map file (allowed: file, files, scen, scen_rows, "
                       "scen_buckets)"),
])
def test_bad_selections_are_config_errors(tmp_path, entry, fragment):
    with pytest.raises(ConfigError) as exc:
        parse_config(scen_cfg(tmp_path, **entry), base=tmp_path)
    assert str(exc.value).startswith(fragment), str(exc.value)


def test_a_scen_of_another_map_is_refused(tmp_path):
    cfg = scen_cfg(tmp_path)
    text = (tmp_path / "den.map.scen").read_text()
    (tmp_path / "other.scen").write_text(text.replace("maps/dao/den.map", "arena.map"))
    with pytest.raises(ConfigError, match=r"maps\[0\].scen: .*other.scen: line 2 is a pair on map 'arena.map' of "
                                          r"height 15, width 25; the entry's map is 'den.map' of height 15, width 25"):
        parse_config(cfg | {"maps": [{"file": "den.map", "scen": "other.scen"}]}, base=tmp_path)
    (tmp_path / "size.scen").write_text(text.replace("\t25\t15\t", "\t25\t16\t", 1))
    with pytest.raises(ConfigError, match="size.scen: line 2 is a pair on map 'maps/dao/den.map' of height 16"):
        parse_config(cfg | {"maps": [{"file": "den.map", "scen": "size.scen"}]}, base=tmp_path)
    with pytest.raises(ConfigError, match="a .scen belongs to one map; give it with file"):
        parse_config(cfg | {"maps": [{"files": ["den.map"], "scen": "den.map.scen"}]}, base=tmp_path)
    (tmp_path / "bad.scen").write_text("version 1\n0\tden.map\t25\t15\t0\t0\n")
    with pytest.raises(ConfigError, match=r"maps\[0\].scen: .*bad.scen: line 2: 6 fields"):
        parse_config(cfg | {"maps": [{"file": "den.map", "scen": "bad.scen"}]}, base=tmp_path)
    (tmp_path / "dir.scen").mkdir()
    with pytest.raises(ConfigError, match="dir.scen: is a directory, not a MovingAI .scen file"):
        parse_config(cfg | {"maps": [{"file": "den.map", "scen": "dir.scen"}]}, base=tmp_path)


def test_a_bad_scen_through_the_cli_is_one_line(tmp_path, capsys):
    scen_cfg(tmp_path)
    (tmp_path / "x.scen").write_text("version 1\n0\tden.map\t25\t15\t0\t0\t30\t0\t1\n")
    toml = tmp_path / "s.toml"
    toml.write_text('robots = 1\n[[maps]]\nfile = "den.map"\nscen = "x.scen"\n')
    err = one_line_error(capsys, ["experiment", str(toml), "--db", str(tmp_path / "s.sqlite")])
    assert "s.toml: maps[0].scen: " in err and "x.scen: line 2: goal (30, 0) is off the 25x15 map" in err
    assert not (tmp_path / "s.sqlite").exists()


def test_the_example_sweep_plans_each_pair_at_its_least_length(tmp_path):
    """examples/movingai.toml: one robot, harm 0, each run's travel is the pair's optimal length."""
    sweep = load_config(ROOT / "examples" / "movingai.toml")
    assert len(sweep.runs) == 10
    run_sweep(sweep, tmp_path / "m.sqlite", workers=1)
    rows = read_runs(tmp_path / "m.sqlite")
    assert len(rows) == 10 and not any(r["error"] for r in rows)
    for r in rows:
        scen = json.loads(r["settings"])["scen"]
        poses = json.loads(r["poses"])
        length = sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(poses, poses[1:]))
        assert abs(length - scen["optimal"]) < 1e-9 and r["objective"] == 1.0
        assert r["start_cell"] == f"{poses[0][1]},{poses[0][2]}" and r["goal_cell"] == f"{poses[-1][1]},{poses[-1][2]}"


def test_bench_b20_agrees_with_networkx():
    """bench/run.py's B20 at its quick size: sraf's least length is networkx's, MCP (corner cutting) no longer."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_run", ROOT / "bench" / "run.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    row = bench.CASES["B20"](bench.QUICK["B20"], 1)
    assert row["case"] == "B20" and row["agree"], row["detail"]
