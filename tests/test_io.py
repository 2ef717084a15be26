"""Map files in and out: CSV, NPY, PNG, PGM and ROS map_server YAML; world coordinates; fuzzed loaders."""

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

import sraf
from sraf import memory
from sraf.errors import MapError
from sraf.files import atomic_write
from sraf.formats.mapfiles import MAP_SUFFIXES, cell_to_world, load_map, save_map, world_to_cell


def write_png(path, array, mode=None):
    Image.fromarray(np.asarray(array), mode=mode).save(path, format="PNG")
    return path


def write_pgm(path, pix, maxval=255):
    pix = np.asarray(pix)
    h, w = pix.shape
    body = pix.astype(np.uint8 if maxval < 256 else ">u2").tobytes()
    path.write_bytes(f"P5\n{w} {h}\n{maxval}\n".encode() + body)
    return path


def ros_yaml(path, image, mode=None, negate=0, occ=0.65, free=0.196, resolution=0.05, origin=(0.0, 0.0, 0.0),
             extra=""):
    lines = [f"image: {image}", f"resolution: {resolution}", f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]",
             f"negate: {negate}", f"occupied_thresh: {occ}", f"free_thresh: {free}"]
    if mode is not None:
        lines.append(f"mode: {mode}")
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


# ----------------------------------------------------------------------------- CSV / NPY


def test_csv_first_line_is_row_0_with_bom_and_blank_lines(tmp_path):
    p = tmp_path / "m.csv"
    p.write_bytes("\ufeff0, 0.5 ,1\n\n0.25,0,0.75\n".encode())
    m = load_map(p)
    assert m.harm.tolist() == [[0.0, 0.5, 1.0], [0.25, 0.0, 0.75]]
    assert m.name == str(p) and m.resolution == 1.0 and m.origin == (0.0, 0.0)


@pytest.mark.parametrize("text, fragment", [
    ("", "empty"),
    ("\n \n", "empty"),
    ("0,0\n0\n", "line 2 has 1 values, the first row has 2"),
    ("0,abc\n", "line 1, column 2: 'abc' is not a number"),
    ("0,0,\n", "line 1, column 3: an empty value"),
    ("0,nan\n", "harm[0, 1] is nan"),
    ("0,1.5\n", "harm[0, 1] = 1.5 is outside [0, 1]"),
    ("-0.1\n", "outside [0, 1]"),
])
def test_bad_csv_names_the_file_and_the_problem(tmp_path, text, fragment):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(MapError) as exc:
        load_map(p)
    assert str(p) in str(exc.value) and fragment in str(exc.value)


def test_npy_loads_real_arrays_and_refuses_others(tmp_path):
    good = tmp_path / "m.npy"
    np.save(good, np.array([[0.0, 0.5]], dtype=np.float32))
    assert load_map(good).harm.tolist() == [[0.0, 0.5]]
    cases = {
        "obj.npy": (np.array([[None]], dtype=object), "dtype object"),
        "cplx.npy": (np.array([[1j]]), "complex128"),
        "one_d.npy": (np.array([0.1, 0.2]), "2-D"),
        # numpy counts timedelta64 as a signed integer: it must still be refused, by its name
        "td.npy": (np.array([[0, 1]], dtype="timedelta64[s]"), r"dtype timedelta64\[s\] \(time spans\)"),
        "dt.npy": (np.array([[0, 1]], dtype="datetime64[s]"), r"dtype datetime64\[s\] \(dates\)"),
        "bool.npy": (np.array([[True, False]]), r"dtype bool \(booleans\)"),
        "text.npy": (np.array([["a"]]), "dtype <U1"),
    }
    for name, (arr, fragment) in cases.items():
        np.save(tmp_path / name, arr, allow_pickle=True)
        with pytest.raises(MapError, match=fragment):
            load_map(tmp_path / name)


def test_npy_with_a_lying_header_is_refused_before_allocating(tmp_path):
    p = tmp_path / "big.npy"
    # a well-formed header claiming 10^10 float64 over 32 data bytes
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (100000, 100000), }".ljust(117) + "\n"
    p.write_bytes(b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode() + bytes(32))
    with pytest.raises(MapError, match="too short"):
        load_map(p)


@pytest.mark.parametrize("ext", ["csv", "yaml"])
def test_missing_directory_and_unknown_extension(tmp_path, ext):
    with pytest.raises(MapError, match="no such map file"):
        load_map(tmp_path / f"nope.{ext}")
    (tmp_path / f"d.{ext}").mkdir()
    with pytest.raises(MapError, match="is a directory"):
        load_map(tmp_path / f"d.{ext}")
    (tmp_path / "m.txt").write_text("0\n")
    with pytest.raises(MapError, match="unknown map format '.txt'"):
        load_map(tmp_path / "m.txt")
    with pytest.raises(MapError, match="no such map file"):  # missing is said before the extension is judged
        load_map(tmp_path / "gone.txt")


def finishes(fn, *args, seconds=10.0):
    """``fn(*args)``'s exception (or None), failing the test if it has not returned within ``seconds`` (it blocked)."""
    import threading

    out = []

    def call():
        try:
            fn(*args)
            out.append(None)
        except Exception as exc:  # noqa: BLE001 - handed to the test
            out.append(exc)

    t = threading.Thread(target=call, daemon=True)
    t.start()
    t.join(seconds)
    assert out, f"still blocked after {seconds} s"
    return out[0]


def assert_special_files_refused(tmp_path, load, error, name, what, device=True):
    """``load`` refuses a named pipe, a socket (and ``/dev/null``) as ``what``, in one line, without blocking."""
    import socket

    (tmp_path / "fifo").mkdir()
    (tmp_path / "sock").mkdir()
    fifo, sock = tmp_path / "fifo" / name, tmp_path / "sock" / name
    os.mkfifo(fifo)
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock))
        files = {"a named pipe (FIFO)": fifo, "a socket": sock} | ({"a character device": "/dev/null"} if device else {})
        for kind, path in files.items():
            exc = finishes(load, path)  # a FIFO must not block the reader
            assert isinstance(exc, error) and str(exc) == (
                f"{path}: is {kind}, not a regular file; a {what} must be a regular file")


def assert_deep_toml_refused(tmp_path, load, error):
    """``load`` reports TOML nested 2000 deep as one line, not a RecursionError."""
    deep = tmp_path / "deep.toml"
    deep.write_text("maps = " + "[" * 2000 + "\n")
    with pytest.raises(error) as exc:
        load(deep)
    assert str(exc.value) == f"{deep}: invalid TOML (arrays or tables nested too deeply)"


def test_special_files_are_refused_without_being_opened(tmp_path):
    assert_special_files_refused(tmp_path, load_map, MapError, "m.csv", "map file")
    # a ROS map's image and harm layer too
    write_pgm(tmp_path / "m.pgm", np.array([[254]], dtype=np.uint8))
    os.mkfifo(tmp_path / "h.npy")
    exc = finishes(load_map, ros_yaml(tmp_path / "m.yaml", "m.pgm", extra="harm: h.npy\n"))
    assert isinstance(exc, MapError) and "h.npy: is a named pipe" in str(exc)
    os.mkfifo(tmp_path / "i.pgm")
    exc = finishes(load_map, ros_yaml(tmp_path / "i.yaml", "i.pgm"))
    assert isinstance(exc, MapError) and "i.pgm: is a named pipe (FIFO), not a regular file; a map image" in str(exc)


def test_available_memory_follows_the_address_space_limit():
    import subprocess
    import sys

    from sraf.memory import available_memory

    assert 0 < available_memory() < 2**60
    code = ("import resource; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, resource.RLIM_INFINITY)); "
            "from sraf.memory import available_memory; print(available_memory())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=os.environ | {"OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"})
    assert 0 <= int(out.stdout) < 2 << 30


# ----------------------------------------------------------------------------- PNG / PGM


def test_png_8_and_16_bit_and_1_bit(tmp_path):
    p8 = write_png(tmp_path / "a.png", np.array([[0, 51, 255]], dtype=np.uint8))
    assert load_map(p8).harm.tolist() == [[0.0, 0.2, 1.0]]
    p16 = write_png(tmp_path / "b.png", np.array([[0, 13107, 65535]], dtype=np.uint16))
    assert load_map(p16).harm.tolist() == [[0.0, 0.2, 1.0]]
    p1 = tmp_path / "c.png"
    Image.fromarray(np.array([[True, False]])).save(p1)
    assert load_map(p1).harm.tolist() == [[1.0, 0.0]]


def test_png_gray_stored_as_rgb_is_read_colour_and_alpha_refused(tmp_path):
    g = np.array([[10, 200]], dtype=np.uint8)
    rgb = np.stack([g, g, g], axis=2)
    assert load_map(write_png(tmp_path / "g.png", rgb)).harm.tolist() == [[10 / 255, 200 / 255]]
    colour = rgb.copy()
    colour[0, 0, 0] = 99
    with pytest.raises(MapError, match="colour image"):
        load_map(write_png(tmp_path / "c.png", colour))
    rgba = np.concatenate([rgb, np.array([[[255], [0]]], dtype=np.uint8)], axis=2)
    with pytest.raises(MapError, match="transparent"):
        load_map(write_png(tmp_path / "t.png", rgba))


def test_bad_png_bytes(tmp_path):
    p = tmp_path / "bad.png"
    p.write_bytes(b"\x89PNG\r\n\x1a\nthis is not a png")
    with pytest.raises(MapError, match="not a readable PNG image"):
        load_map(p)
    # a valid image of another format with a .png name is refused too
    Image.fromarray(np.zeros((2, 2), np.uint8)).save(tmp_path / "bmp.png", format="BMP")
    with pytest.raises(MapError, match="PNG"):
        load_map(tmp_path / "bmp.png")


def test_pgm_uses_its_maxval_exactly_binary_and_plain(tmp_path):
    p = write_pgm(tmp_path / "a.pgm", [[0, 50, 100], [25, 75, 1]], maxval=100)
    assert load_map(p).harm.tolist() == [[0.0, 0.5, 1.0], [0.25, 0.75, 0.01]]
    p16 = write_pgm(tmp_path / "b.pgm", [[0, 500, 1000]], maxval=1000)
    assert load_map(p16).harm.tolist() == [[0.0, 0.5, 1.0]]
    plain = tmp_path / "c.pgm"
    plain.write_text("P2\n# a comment\n2 1\n4\n1 4\n")
    assert load_map(plain).harm.tolist() == [[0.25, 1.0]]


@pytest.mark.parametrize("data, fragment", [
    (b"P5\n2 2\n255\n\x00", "truncated"),
    (b"P6\n1 1\n255\n\x00\x00\x00", "colour PPM"),
    (b"P5\n2 1\n0\n\x00\x00", "maxval 0"),
    (b"P5\n2 x\n255\n\x00\x00", "non-integer"),
    (b"P2\n2 1\n10\n3 11\n", "above its maxval 10 \\(up to 11\\)"),
    (b"P2\n2 1\n10\n-3 4\n", r"negative pixel value \(-3\); PGM pixels are unsigned, 0..maxval 10"),
    (b"GIF89a", "not a PGM"),
])
def test_bad_pgm(tmp_path, data, fragment):
    p = tmp_path / "bad.pgm"
    p.write_bytes(data)
    with pytest.raises(MapError, match=fragment):
        load_map(p)


# ----------------------------------------------------------------------------- ROS map_server YAML


def test_ros_trinary_follows_nav2_thresholds(tmp_path):
    # map_saver's trinary values: 254 free, 0 occupied, 205 unknown; plus two in-between greys
    pix = np.array([[254, 0, 205], [230, 100, 254]], dtype=np.uint8)
    write_pgm(tmp_path / "m.pgm", pix)
    m = load_map(ros_yaml(tmp_path / "m.yaml", "m.pgm", resolution=0.05, origin=(-1.5, 2.0, 0.3)))
    occ = 1.0 - pix / 255.0  # nav2: occupied if occ > 0.65, free if occ < 0.196, else unknown
    expect = ~(occ < 0.196)
    assert m.obstacles.tolist() == expect.tolist() == [[False, True, True], [False, True, False]]
    assert m.harm.tolist() == [[0.0] * 3] * 2  # harm comes from a layer or threats
    assert m.resolution == 0.05 and m.origin == (-1.5, 2.0)
    assert m.meta["mode"] == "trinary" and m.meta["origin_yaw"] == 0.3
    # negate swaps the meaning of shades, not the thresholds
    n = load_map(ros_yaml(tmp_path / "n.yaml", "m.pgm", negate=1))
    assert n.obstacles.tolist() == (~(pix / 255.0 < 0.196)).tolist()


def test_ros_alpha_rules_differ_by_mode(tmp_path):
    # gray + alpha: white transparent, black transparent, white opaque
    la = np.array([[[255, 0], [0, 0], [255, 255]]], dtype=np.uint8)
    write_png(tmp_path / "la.png", la, mode="LA")
    tri = load_map(ros_yaml(tmp_path / "t.yaml", "la.png", mode="trinary"))
    # trinary averages alpha in: white transparent -> shade 3/4, occ 1/4, neither free nor occupied
    assert tri.obstacles.tolist() == [[True, True, False]]
    sc = load_map(ros_yaml(tmp_path / "s.yaml", "la.png", mode="scale"))
    assert sc.obstacles.tolist() == [[True, True, False]]  # transparent -> unknown
    raw = load_map(ros_yaml(tmp_path / "r.yaml", "la.png", mode="raw"))
    # raw ignores alpha: value 0 -> harm 0 (free); 255 -> obstacle
    assert raw.obstacles.tolist() == [[True, False, True]] and raw.harm[0, 1] == 0.0


def test_ros_scale_in_between_cells_stay_free(tmp_path):
    pix = np.array([[255, 128, 0]], dtype=np.uint8)
    write_png(tmp_path / "s.png", pix)
    m = load_map(ros_yaml(tmp_path / "s.yaml", "s.png", mode="scale", free=0.25))
    assert m.obstacles.tolist() == [[False, False, True]]


def test_ros_raw_is_percent_harm_and_other_values_obstacles(tmp_path):
    pix = np.array([[0, 1, 50], [100, 101, 255]], dtype=np.uint8)
    write_pgm(tmp_path / "r.pgm", pix)
    m = load_map(ros_yaml(tmp_path / "r.yaml", "r.pgm", mode="raw"))
    assert m.harm.tolist() == [[0.0, 0.01, 0.5], [1.0, 0.0, 0.0]]
    assert m.obstacles.tolist() == [[False, False, False], [False, True, True]]


def test_ros_harm_layer_and_image_in_a_subdirectory(tmp_path):
    (tmp_path / "maps").mkdir()
    write_pgm(tmp_path / "maps" / "occ.pgm", np.array([[254, 0], [254, 254]], dtype=np.uint8))
    np.savetxt(tmp_path / "maps" / "h.csv", [[0.1, 0.2], [0.3, 0.4]], delimiter=",")
    m = load_map(ros_yaml(tmp_path / "w.yaml", "maps/occ.pgm", extra="harm: maps/h.csv\n"))
    assert m.harm.tolist() == [[0.1, 0.2], [0.3, 0.4]] and m.obstacles.tolist() == [[False, True], [False, False]]
    np.savetxt(tmp_path / "maps" / "h3.csv", [[0.1, 0.2, 0.3]], delimiter=",")
    with pytest.raises(MapError, match="'harm' layer 'maps/h3.csv' is 1x3, the image is 2x2"):
        load_map(ros_yaml(tmp_path / "x.yaml", "maps/occ.pgm", extra="harm: maps/h3.csv\n"))
    np.savetxt(tmp_path / "maps" / "hbad.csv", [[0.1, 2.0], [0.3, 0.4]], delimiter=",")
    with pytest.raises(MapError, match="hbad.csv: harm"):
        load_map(ros_yaml(tmp_path / "y.yaml", "maps/occ.pgm", extra="harm: maps/hbad.csv\n"))


def test_ros_absolute_image_path(tmp_path):
    img = write_pgm(tmp_path / "abs.pgm", np.array([[254]], dtype=np.uint8))
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    assert load_map(ros_yaml(sub / "m.yaml", str(img))).shape == (1, 1)


@pytest.mark.parametrize("text, fragment", [
    ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n", "missing key 'free_thresh'"),
    ("resolution: 0.1\n", "missing keys 'image', 'origin'"),
    ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n"
     "mode: fancy\n", "'mode' 'fancy' is unknown"),
    ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "'origin' must be [x, y, yaw]"),
    ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "'resolution' must be positive"),
    ("image: m.pgm\nresolution: abc\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "'resolution' must be a number"),
    ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.2\nfree_thresh: 0.6\n",
     "must be below 'occupied_thresh'"),
    ("image: gone.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
     "image file"),
    ("- just\n- a list\n", "must be a mapping"),
    ("image: [unclosed\n", "invalid YAML"),
    ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n"
     "harm: h.txt\n", "'harm' layer 'h.txt' must be"),
])
def test_bad_ros_yaml(tmp_path, text, fragment):
    write_pgm(tmp_path / "m.pgm", np.array([[254]], dtype=np.uint8))
    p = tmp_path / "m.yaml"
    p.write_text(text)
    with pytest.raises(MapError) as exc:
        load_map(p)
    assert str(p) in str(exc.value) and fragment in str(exc.value)


# ----------------------------------------------------------------------------- saving


def random_map(rng, shape=(4, 5), obstacles=False, **kw):
    harm = rng.random(shape)
    obs = rng.random(shape) < 0.3 if obstacles else None
    return sraf.ThreatMap(harm, obs, **kw)


def test_map_suffixes_are_the_documented_formats_and_case_blind(tmp_path):
    # sraf plan tells a map file from a scenario file by these extensions
    assert MAP_SUFFIXES == (".csv", ".npy", ".png", ".pgm", ".yaml", ".yml", ".map", ".tif", ".tiff", ".vrt", ".asc", ".img",
                            ".hgt", ".jp2", ".nc", ".grd", ".bil", ".dem")
    (tmp_path / "UP.CSV").write_text("0.5,0\n")
    assert load_map(tmp_path / "UP.CSV").harm.tolist() == [[0.5, 0.0]]
    save_map(sraf.ThreatMap([[0.25]]), tmp_path / "o.NPY")
    assert np.load(tmp_path / "o.NPY").tolist() == [[0.25]]
    assert sorted(os.listdir(tmp_path)) == ["UP.CSV", "o.NPY"]  # no stray file beside it


def test_saved_files_hold_what_docs_say(tmp_path):
    """The bytes on disk, read without sraf: %.17g CSV, float64 NPY, 16-bit PNG and PGM, raw-mode ROS YAML."""
    m = sraf.ThreatMap([[0.0, 0.1], [0.5, 1.0]], resolution=0.5, origin=(1.0, 2.0))
    save_map(m, tmp_path / "m.csv")
    assert (tmp_path / "m.csv").read_text() == "0,0.10000000000000001\n0.5,1\n"
    save_map(m, tmp_path / "m.npy")
    arr = np.load(tmp_path / "m.npy")
    assert arr.dtype == np.float64 and arr.tolist() == [[0.0, 0.1], [0.5, 1.0]]
    save_map(m, tmp_path / "m.png")
    with Image.open(tmp_path / "m.png") as img:
        assert np.array(img).tolist() == [[0, 6554], [32768, 65535]]  # round(harm * 65535)
    save_map(m, tmp_path / "m.pgm")
    assert (tmp_path / "m.pgm").read_bytes() == b"P5\n2 2\n65535\n" + bytes([0, 0, 0x19, 0x9A, 0x80, 0, 0xFF, 0xFF])
    save_map(m, tmp_path / "w.yml")
    import yaml
    doc = yaml.safe_load((tmp_path / "w.yml").read_text())
    assert doc == {"image": "w.png", "mode": "raw", "resolution": 0.5, "origin": [1.0, 2.0, 0.0], "negate": 0,
                   "occupied_thresh": 0.65, "free_thresh": 0.25}
    with Image.open(tmp_path / "w.png") as img:
        assert np.array(img).tolist() == [[0, 10], [50, 100]]


def test_missing_harm_layer_is_named(tmp_path):
    write_pgm(tmp_path / "m.pgm", np.array([[254]], dtype=np.uint8))
    with pytest.raises(MapError, match=r"h\.npy: no such map file"):
        load_map(ros_yaml(tmp_path / "m.yaml", "m.pgm", extra="harm: h.npy\n"))
    with pytest.raises(MapError, match=r"'harm' must be a file name \(\.csv, \.npy, \.png or \.pgm\)"):
        load_map(ros_yaml(tmp_path / "n.yaml", "m.pgm", extra="harm: 3\n"))


def test_extras_in_pyproject_match_sraf_optional():
    """pip's extras and the ones sraf names in its errors are the same; the test extra installs them all."""
    import pathlib
    import re
    import tomllib

    from sraf.optional import EXTRAS
    project = tomllib.loads((pathlib.Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]

    def names(reqs):
        return [re.split(r"[<>=!~ ]", r, maxsplit=1)[0] for r in reqs]

    assert {e: tuple(names(extras[e])) for e in EXTRAS} == EXTRAS == {
        "sim": ("ir-sim",), "ros": ("rosbags",), "dask": ("dask[distributed]",), "geo": ("rasterio", "pyproj")}
    assert extras["all"] == ["sraf[sim,ros,dask,geo]"]
    assert "sraf[all]" in extras["test"]
    core = names(project["dependencies"])
    assert not {n.split("[")[0] for reqs in EXTRAS.values() for n in reqs} & {n.split("[")[0] for n in core}


@pytest.mark.parametrize("ext, tol", [("csv", 0.0), ("npy", 0.0), ("png", 0.5 / 65535), ("pgm", 0.5 / 65535)])
def test_save_load_round_trip(tmp_path, ext, tol):
    m = random_map(np.random.default_rng(1))
    save_map(m, tmp_path / f"m.{ext}")
    back = load_map(tmp_path / f"m.{ext}")
    assert back.shape == m.shape and np.abs(back.harm - m.harm).max() <= tol + 1e-15
    assert sorted(os.listdir(tmp_path)) == [f"m.{ext}"]  # no temporary files left


def test_yaml_round_trip_is_raw_percent_and_exact(tmp_path):
    pct = np.array([[0, 7, 50], [100, 33, 1]]) / 100.0
    obs = np.array([[False, False, True], [False, False, False]])
    m = sraf.ThreatMap(np.where(obs, 0.0, pct), obs, resolution=0.25, origin=(-3.0, 4.5))
    save_map(m, tmp_path / "p.yaml")
    assert sorted(os.listdir(tmp_path)) == ["p.png", "p.yaml"]
    pix = np.array(Image.open(tmp_path / "p.png"))
    assert pix.tolist() == [[0, 7, 255], [100, 33, 1]]  # what a ROS user sees in raw mode
    back = load_map(tmp_path / "p.yaml")
    assert np.array_equal(back.harm, m.harm) and np.array_equal(back.obstacles, obs)
    assert (back.resolution, back.origin) == (0.25, (-3.0, 4.5))
    # harm that is not a whole percent goes to an exact sidecar layer
    fine = random_map(np.random.default_rng(2), obstacles=True, resolution=0.1)
    save_map(fine, tmp_path / "f.yaml")
    assert "harm: f_harm.npy" in (tmp_path / "f.yaml").read_text()
    back = load_map(tmp_path / "f.yaml")
    assert np.array_equal(back.harm, fine.harm) and np.array_equal(back.obstacles, fine.obstacles)


def test_harm_only_formats_refuse_obstacles_and_unknown_suffix(tmp_path):
    m = random_map(np.random.default_rng(3), obstacles=True)
    for ext in ("csv", "npy", "png", "pgm"):
        with pytest.raises(MapError, match="save it as .yaml"):
            save_map(m, tmp_path / f"m.{ext}")
    with pytest.raises(MapError, match="unknown map format"):
        save_map(m, tmp_path / "m.jpg")
    assert os.listdir(tmp_path) == []


def test_atomic_write_leaves_nothing_when_the_writer_fails(tmp_path):
    target = tmp_path / "out.csv"

    def half(p):
        p.write_text("0.1,0.2\n0.3")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, half)
    assert os.listdir(tmp_path) == []
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        atomic_write(target, half)
    assert target.read_text() == "old\n" and os.listdir(tmp_path) == ["out.csv"]


def test_atomic_write_gives_normal_permissions_and_names_a_missing_directory(tmp_path):
    save_map(sraf.ThreatMap([[0.5]]), tmp_path / "m.csv")
    mask = os.umask(0)
    os.umask(mask)
    assert (tmp_path / "m.csv").stat().st_mode & 0o777 == 0o666 & ~mask
    with pytest.raises(sraf.SrafError, match="does not exist"):
        save_map(sraf.ThreatMap([[0.5]]), tmp_path / "no" / "m.csv")


# ----------------------------------------------------------------------------- world coordinates


def test_world_coordinates_follow_ros_conventions():
    m = sraf.ThreatMap(np.zeros((3, 4)), resolution=2.0, origin=(-10.0, 5.0))
    # the lower-left corner of the map is the origin: the bottom-left cell's centre is one half cell in
    assert cell_to_world(m, 2, 0) == (-9.0, 6.0)
    # row 0 is the top: y grows towards row 0; x grows with the column
    assert cell_to_world(m, 0, 3) == (-10.0 + 7.0, 5.0 + 5.0)
    assert world_to_cell(m, -10.0, 5.0) == (2, 0)
    assert world_to_cell(m, -2.0001, 10.9999) == (0, 3)
    with pytest.raises(MapError, match="off the map"):
        world_to_cell(m, -2.0, 6.0)  # right edge belongs to no cell
    with pytest.raises(MapError, match="off the map"):
        world_to_cell(m, -9.0, 4.99)


@settings(max_examples=50, deadline=None)
@given(h=st.integers(1, 30), w=st.integers(1, 30), res=st.floats(0.01, 10), ox=st.floats(-1e3, 1e3),
       oy=st.floats(-1e3, 1e3))
def test_world_round_trip_every_cell(h, w, res, ox, oy):
    m = sraf.ThreatMap(np.zeros((h, w)), resolution=res, origin=(ox, oy))
    rr, cc = np.mgrid[0:h, 0:w]
    x, y = cell_to_world(m, rr, cc)
    # written out here: the origin is the lower-left corner, row 0 the top row, y up
    assert np.allclose(x, ox + (cc + 0.5) * res, rtol=0, atol=1e-9)
    assert np.allclose(y, oy + (h - 1 - rr + 0.5) * res, rtol=0, atol=1e-9)
    r2, c2 = world_to_cell(m, x, y)
    assert np.array_equal(r2, rr) and np.array_equal(c2, cc)


# ----------------------------------------------------------------------------- fuzzing


def _load_or_maperror(path):
    try:
        m = load_map(path)
    except MapError as exc:
        assert str(exc) and "\n" not in str(exc)
        return None
    assert isinstance(m, sraf.ThreatMap)
    assert np.all((m.harm >= 0) & (m.harm <= 1))
    return m


_FUZZ = settings(max_examples=120, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture])


@_FUZZ
@given(data=st.binary(max_size=400), ext=st.sampled_from(["csv", "npy", "png", "pgm", "yaml"]))
def test_fuzz_any_bytes(tmp_path, data, ext):
    p = tmp_path / f"f.{ext}"
    p.write_bytes(data)
    _load_or_maperror(p)


_PREFIXES = {
    "png": b"\x89PNG\r\n\x1a\n",
    "pgm": b"P5\n3 2\n255\n",
    "npy": b"\x93NUMPY\x01\x00v\x00{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2), }",
    "csv": b"0.5,0.25\n",
}


@_FUZZ
@given(data=st.binary(max_size=300), ext=st.sampled_from(sorted(_PREFIXES)))
def test_fuzz_valid_looking_headers(tmp_path, data, ext):
    # bytes behind a plausible header reach the decoders' deeper paths
    p = tmp_path / f"h.{ext}"
    p.write_bytes(_PREFIXES[ext] + data)
    _load_or_maperror(p)


_YAML_VALUES = st.one_of(st.none(), st.booleans(), st.integers(-5, 300), st.floats(allow_nan=True),
                         st.text(max_size=8), st.lists(st.floats(-2, 2), max_size=4),
                         st.sampled_from(["m.pgm", "m.png", "raw", "scale", "trinary", "h.csv"]))
_YAML_KEYS = st.sampled_from(["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode",
                              "harm", "other"])


@_FUZZ
@given(doc=st.dictionaries(_YAML_KEYS, _YAML_VALUES, max_size=9))
def test_fuzz_ros_yaml_documents(tmp_path, doc):
    import yaml

    write_pgm(tmp_path / "m.pgm", np.array([[254, 0, 100]], dtype=np.uint8))
    write_png(tmp_path / "m.png", np.array([[0, 50, 255]], dtype=np.uint8))
    np.savetxt(tmp_path / "h.csv", [[0.1, 0.2, 0.3]], delimiter=",")
    p = tmp_path / "d.yaml"
    p.write_text(yaml.safe_dump(doc))
    _load_or_maperror(p)


def test_maps_that_cannot_fit_are_refused_before_decoding(tmp_path, monkeypatch):
    from sraf.formats import mapfiles

    np.save(tmp_path / "m.npy", np.zeros((10, 10), np.float32))
    write_png(tmp_path / "m.png", np.zeros((10, 10), np.uint8))
    write_pgm(tmp_path / "m.pgm", np.zeros((10, 10), np.uint8))
    (tmp_path / "p.pgm").write_text("P2\n10 10\n255\n" + "0 " * 100)
    for name in ("m.npy", "m.png", "m.pgm", "p.pgm"):
        assert load_map(tmp_path / name).shape == (10, 10)
    monkeypatch.setattr(memory, "available_memory", lambda: 1000)
    with pytest.raises(MapError, match=r"m.npy: loading its 10x10 float32 array needs 1.2 KiB, but 1000 B of memory "
                                       r"is available; use a smaller map$"):
        load_map(tmp_path / "m.npy")
    for name in ("m.png", "m.pgm", "p.pgm"):
        with pytest.raises(MapError, match=rf"{name}: decoding its 10x10 pixels needs 4.7 KiB, but 1000 B of memory "
                                           r"is available; use a smaller map$"):
            load_map(tmp_path / name)

    def exhausted(path):
        raise MemoryError

    monkeypatch.setitem(mapfiles._FORMATS, ".csv", mapfiles._MapFormat(read=exhausted, write=None))
    (tmp_path / "m.csv").write_text("0\n")
    with pytest.raises(MapError, match=r"m.csv: too large to load: ran out of memory \(1000 B available\)"):
        load_map(tmp_path / "m.csv")
