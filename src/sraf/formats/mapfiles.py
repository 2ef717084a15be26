"""Reading and writing threat maps; world coordinates of cells.

Every loader returns a validated :class:`sraf.ThreatMap`; every problem is a
:class:`sraf.MapError` whose one-line message names the file and what is wrong.
Every writer is atomic (a temporary file renamed into place), so a failed save
never leaves a partial file.

Formats (chosen by the file's extension, one entry each in the table
``_FORMATS`` of readers and writers; see ``docs/maps.md``):

``.csv``
    Harm probabilities, comma-separated, first line = row 0 (the top).
``.npy``
    A 2-D array of real numbers (``allow_pickle=False``).
``.png``, ``.pgm``
    A grayscale image, brighter = more harm: ``harm = pixel / max`` where max
    is 255 (8-bit PNG), 65535 (16-bit PNG) or the PGM's maxval; 1-bit PNGs give
    0 or 1.  Colour images whose channels are all equal are read as gray;
    other colour images and images with transparency are refused.
``.tif``, ``.tiff`` and other rasters rasterio opens (``.vrt``, ``.asc``, ``.img``, ...)
    A single-band georeferenced raster of harm in ``[0, 1]`` (nodata cells are obstacles), with its
    CRS and transform (:mod:`sraf.formats.raster`, the ``geo`` extra); written back as a float64
    GeoTIFF with the map's CRS and transform, obstacles as nodata.
``.yaml``, ``.yml``
    A ROS ``map_server`` map (``image``, ``resolution``, ``origin``,
    ``negate``, ``occupied_thresh``, ``free_thresh``, ``mode``), read by the
    rules of nav2's ``map_io``.  ``raw`` mode: pixel values 0-100 are harm in
    percent, other values are obstacles.  ``trinary``/``scale`` mode: the image
    is an obstacle map (occupied and unknown cells are obstacles) and the harm
    comes from the optional sraf key ``harm: FILE`` (a ``.csv``/``.npy``/
    ``.png``/``.pgm`` next to the YAML), else it is 0 everywhere (add threats
    in a scenario file).
``.map``
    A MovingAI grid benchmark map (``sraf.formats.movingai``): obstacles, harm 0.
"""

from __future__ import annotations

import math
import os
import re
import stat
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import memory
from ..budget import check_memory, format_bytes
from ..errors import MapError, SrafError
from ..files import atomic_write
from ..model.maps import ThreatMap
from ..model.timeline import as_map_stack
from .movingai import read_map as _read_movingai
from .movingai import write_map as _write_movingai

__all__ = [
    "load_map",
    "save_map",
    "check_input_file",
    "cell_to_world",
    "world_to_cell",
    "MAP_SUFFIXES",
    "ROS_MODES",
]

#: ROS map_server image modes (nav2 ``map_io``)
ROS_MODES = ("trinary", "scale", "raw")
#: image formats Pillow may decode for a ROS map (PGM has its own exact reader)
_ROS_IMAGE_FORMATS = ("PNG", "BMP", "TIFF", "GIF", "PPM")
#: thresholds nav2's map_saver writes; raw mode ignores them but nav2 requires the keys
_SAVE_OCCUPIED, _SAVE_FREE = 0.65, 0.25


# ----------------------------------------------------------------------------- CSV / NPY


def _read_csv(path: Path) -> np.ndarray:
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise MapError(f"{path}: not a text CSV file (not UTF-8)") from None
    rows = []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split(",")
        try:
            rows.append([float(v) for v in fields])
        except ValueError:
            j, bad = next((j, v) for j, v in enumerate(fields, start=1) if not _is_float(v))
            what = "an empty value" if not bad.strip() else f"{bad.strip()[:40]!r} is not a number"
            raise MapError(f"{path}: line {i}, column {j}: {what}") from None
        if len(rows[-1]) != len(rows[0]):
            raise MapError(f"{path}: line {i} has {len(rows[-1])} values, the first row has {len(rows[0])} (ragged rows)")
    if not rows:
        raise MapError(f"{path}: the file is empty")
    return np.array(rows, dtype=np.float64)


def _is_float(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True


#: numpy dtype kinds a harm array may have: signed and unsigned integers, floats
_REAL_KINDS = "iuf"
_KIND_NAMES = {"b": "booleans", "c": "complex numbers", "m": "time spans", "M": "dates", "O": "Python objects",
               "S": "bytes", "U": "text", "V": "records"}


def _read_npy(path: Path) -> np.ndarray:
    fmt = np.lib.format
    try:
        with open(path, "rb") as f:
            version = fmt.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = fmt.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = fmt.read_array_header_2_0(f)
            else:
                raise ValueError(f"unsupported .npy version {version}")
            data_bytes = os.fstat(f.fileno()).st_size - f.tell()
    except (ValueError, EOFError, SyntaxError, TypeError, OverflowError) as exc:
        raise MapError(f"{path}: not a readable .npy array ({_first_line(exc)})") from None
    # by kind, not np.issubdtype(dtype, np.number): numpy counts timedelta64 as an integer
    if dtype.kind not in _REAL_KINDS:
        raise MapError(f"{path}: array dtype {dtype} ({_KIND_NAMES.get(dtype.kind, 'not numbers')}) is not real "
                       "numbers; save the harm as a float or integer array")
    # Check the declared size against the file before numpy allocates it: a
    # corrupt header must not cost gigabytes.
    if math.prod(shape) * dtype.itemsize > data_bytes:
        raise MapError(f"{path}: header declares a {shape} array but the file is too short (truncated?)")
    # the array as stored, and the float64 harm grid made of it
    check_memory(str(path), f"loading its {_shape(shape)} {dtype} array needs",
                 math.prod(shape) * (dtype.itemsize + np.dtype(np.float64).itemsize), "use a smaller map", MapError)
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, EOFError) as exc:
        raise MapError(f"{path}: not a readable .npy array ({_first_line(exc)})") from None


# ----------------------------------------------------------------------------- images


#: peak bytes a pixel costs while an image becomes a harm grid: its integer value, the float64 RGB
#: copy that colour and alpha checks read, and the harm grid
_BYTES_PER_PIXEL = 8 + 3 * 8 + 8 + 8


def _check_pixels(path: Path, w: int, h: int) -> None:
    """Refuse a ``w`` x ``h`` image whose decoding would not fit in memory (read from its header, before decoding)."""
    check_memory(str(path), f"decoding its {w}x{h} pixels needs", w * h * _BYTES_PER_PIXEL, "use a smaller map", MapError)


_PNM_TOKEN = re.compile(rb"(?:\s|#[^\n\r]*[\n\r])*([^\s#]+)")


def _read_pgm(path: Path) -> tuple[np.ndarray, int]:
    """(integer pixel grid, maxval) of a binary (P5) or plain (P2) PGM."""
    data = path.read_bytes()
    pos, tokens = 0, []
    for _ in range(4):
        m = _PNM_TOKEN.match(data, pos)
        if not m:
            raise MapError(f"{path}: not a PGM image (incomplete header)")
        tokens.append(m.group(1))
        pos = m.end()
    magic = tokens[0]
    if magic in (b"P3", b"P6"):
        raise MapError(f"{path}: a colour PPM image; sraf reads grayscale PGM (P2/P5) only")
    if magic not in (b"P2", b"P5"):
        raise MapError(f"{path}: not a PGM image (magic number {magic[:8]!r}, expected P5 or P2)")
    try:
        w, h, maxval = (int(t) for t in tokens[1:])
    except ValueError:
        raise MapError(f"{path}: PGM header has a non-integer width, height or maxval") from None
    if w < 1 or h < 1:
        raise MapError(f"{path}: PGM image is {w}x{h}; it must have at least one pixel")
    if not 1 <= maxval <= 65535:
        raise MapError(f"{path}: PGM maxval {maxval} is outside 1..65535")
    _check_pixels(path, w, h)
    n = w * h
    if magic == b"P5":
        pos += 1  # exactly one whitespace byte ends the header
        itemsize = 1 if maxval < 256 else 2
        if len(data) - pos < n * itemsize:
            raise MapError(f"{path}: PGM image data is truncated ({w}x{h} pixels declared)")
        dtype = np.uint8 if itemsize == 1 else np.dtype(">u2")
        pix = np.frombuffer(data, dtype=dtype, count=n, offset=pos).astype(np.int64)
    else:
        words = data[pos:].split()
        if len(words) < n:
            raise MapError(f"{path}: PGM image data is truncated ({w}x{h} pixels declared)")
        try:
            pix = np.array([int(v) for v in words[:n]], dtype=np.int64)
        except ValueError:
            raise MapError(f"{path}: PGM pixel values must be integers") from None
    if (pix < 0).any():
        raise MapError(f"{path}: PGM has a negative pixel value ({int(pix.min())}); PGM pixels are unsigned, "
                       f"0..maxval {maxval}")
    if (pix > maxval).any():
        raise MapError(f"{path}: PGM has pixel values above its maxval {maxval} (up to {int(pix.max())})")
    return pix.reshape(h, w), maxval


def _pillow_channels(path: Path, formats) -> tuple[np.ndarray, np.ndarray | None]:
    """(HxWx3 colour in [0, 1], HxW alpha in [0, 1] or None) of an image read with Pillow."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path, formats=list(formats)) as img:
                _check_pixels(path, *img.size)
                img.load()
                mode = img.mode
                if mode == "P":
                    img = img.convert("RGBA" if "transparency" in img.info else "RGB")
                elif mode == "PA":
                    img = img.convert("RGBA")
                mode = img.mode
                arr = np.array(img)
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        raise MapError(f"{path}: image is too large to be a map") from None
    except MapError:
        raise
    # Pillow's decoders raise a zoo of exception types on corrupt data (OSError,
    # SyntaxError, struct.error, zlib.error, IndexError, ...): any of them means
    # "not a readable image", which the user must hear as one clean line.
    except Exception as exc:  # noqa: BLE001
        raise MapError(f"{path}: not a readable {'/'.join(formats)} image ({_first_line(exc)})") from None
    if arr.ndim < 2 or arr.size == 0:
        raise MapError(f"{path}: image has no pixels")
    if mode == "1":
        gray = arr.astype(np.float64)
        return np.repeat(gray[..., None], 3, axis=2), None
    if mode == "L":
        gray = arr.astype(np.float64) / 255.0
        return np.repeat(gray[..., None], 3, axis=2), None
    if mode in ("I;16", "I;16L", "I;16B", "I;16N", "I"):
        if arr.min() < 0 or arr.max() > 65535:
            raise MapError(f"{path}: {mode} image has values outside 0..65535")
        gray = arr.astype(np.float64) / 65535.0
        return np.repeat(gray[..., None], 3, axis=2), None
    if mode == "LA":
        gray = arr[..., 0].astype(np.float64) / 255.0
        return np.repeat(gray[..., None], 3, axis=2), arr[..., 1].astype(np.float64) / 255.0
    if mode == "RGB":
        return arr.astype(np.float64) / 255.0, None
    if mode == "RGBA":
        return arr[..., :3].astype(np.float64) / 255.0, arr[..., 3].astype(np.float64) / 255.0
    raise MapError(f"{path}: image mode {mode} is not supported; save it as 8- or 16-bit grayscale")


def _image_channels(path: Path, formats) -> tuple[np.ndarray, np.ndarray | None]:
    if path.suffix.lower() == ".pgm":
        pix, maxval = _read_pgm(path)
        gray = pix.astype(np.float64) / maxval
        return np.repeat(gray[..., None], 3, axis=2), None
    return _pillow_channels(path, formats)


def _read_gray_harm(path: Path) -> np.ndarray:
    rgb, alpha = _image_channels(path, ("PNG",))
    if alpha is not None and (alpha < 1.0).any():
        raise MapError(f"{path}: image has transparent pixels; a harm map must be opaque grayscale")
    if not ((rgb[..., 0] == rgb[..., 1]).all() and (rgb[..., 1] == rgb[..., 2]).all()):
        raise MapError(f"{path}: a colour image; a harm map must be grayscale (harm = pixel / max, brighter = more harm)")
    return rgb[..., 0].copy()


def _read_pgm_harm(path: Path) -> np.ndarray:
    pix, maxval = _read_pgm(path)
    return pix.astype(np.float64) / maxval


# ----------------------------------------------------------------------------- ROS map_server YAML


def _yaml_number(path: Path, doc: dict, key: str) -> float:
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MapError(f"{path}: '{key}' must be a number, got {v!r}")
    if not math.isfinite(v):
        raise MapError(f"{path}: '{key}' must be finite, got {v!r}")
    return float(v)


def _read_ros_yaml(path: Path) -> ThreatMap:
    import yaml

    try:
        text = path.read_bytes().decode("utf-8-sig")
        doc = yaml.safe_load(text)
    except UnicodeDecodeError:
        raise MapError(f"{path}: not a text YAML file (not UTF-8)") from None
    except (yaml.YAMLError, RecursionError, ValueError) as exc:
        raise MapError(f"{path}: invalid YAML ({_first_line(exc)})") from None
    if not isinstance(doc, dict):
        raise MapError(f"{path}: a ROS map YAML must be a mapping of keys (image, resolution, origin, ...)")
    # nav2's loadMapYaml requires all of these; 'mode' defaults to trinary.
    required = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
    missing = [k for k in required if k not in doc]
    if missing:
        raise MapError(f"{path}: missing key{'s' if len(missing) > 1 else ''} {', '.join(repr(k) for k in missing)} "
                       "(a ROS map needs image, resolution, origin, negate, occupied_thresh, free_thresh)")
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise MapError(f"{path}: 'image' must be a file name, got {image!r}")
    resolution = _yaml_number(path, doc, "resolution")
    if resolution <= 0:
        raise MapError(f"{path}: 'resolution' must be positive (metres per cell), got {doc['resolution']!r}")
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise MapError(f"{path}: 'origin' must be [x, y, yaw], got {origin!r}")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in origin):
        raise MapError(f"{path}: 'origin' values must be finite numbers, got {origin!r}")
    negate = doc["negate"]
    if not isinstance(negate, (bool, int)):
        raise MapError(f"{path}: 'negate' must be 0, 1, true or false, got {negate!r}")
    occ_th = _yaml_number(path, doc, "occupied_thresh")
    free_th = _yaml_number(path, doc, "free_thresh")
    mode = doc.get("mode", "trinary")
    if not isinstance(mode, str) or mode.strip().lower() not in ROS_MODES:
        raise MapError(f"{path}: 'mode' {mode!r} is unknown; choose one of {', '.join(ROS_MODES)}")
    mode = mode.strip().lower()
    if mode != "raw":
        if not (0.0 <= free_th <= 1.0 and 0.0 <= occ_th <= 1.0):
            raise MapError(f"{path}: 'free_thresh' and 'occupied_thresh' must be in [0, 1]")
        if free_th > occ_th or (mode == "scale" and free_th == occ_th):
            raise MapError(f"{path}: 'free_thresh' ({free_th:g}) must be below 'occupied_thresh' ({occ_th:g})")

    img_path = Path(image) if os.path.isabs(image) else path.parent / image
    if not img_path.exists():
        raise MapError(f"{path}: image file {str(img_path)!r} not found (it is relative to the YAML)")
    check_input_file(img_path, "map image")
    rgb, alpha = _image_channels(img_path, _ROS_IMAGE_FORMATS)

    # nav2 map_io: shade = mean of R, G, B (and, in trinary mode only, the alpha
    # channel); occ = shade if negate else 1 - shade.
    if mode == "trinary" and alpha is not None:
        shade = (rgb.sum(axis=2) + alpha) / 4.0
    else:
        shade = rgb.mean(axis=2)
    occ = shade if negate else 1.0 - shade
    harm = np.zeros(shade.shape)
    if mode == "raw":
        # nav2 ignores negate and thresholds here: value = round(shade * 255).
        value = np.floor(shade * 255.0 + 0.5)
        obstacles = (value < 0) | (value > 100)
        harm = np.where(obstacles, 0.0, value / 100.0)
    else:
        occupied = occ > occ_th
        free = occ < free_th
        if mode == "trinary":
            obstacles = ~free
        else:
            # scale: transparent -> unknown; in-between values are occupancy
            # probabilities of cells one may enter, so they stay free here.
            unknown = np.zeros(shade.shape, bool) if alpha is None else alpha < 1.0
            obstacles = unknown | occupied
    layer = doc.get("harm")
    if layer is not None:
        harm = _read_harm_layer(path, layer, shade.shape)
    meta = {"format": "ros-yaml", "image": str(img_path), "mode": mode, "negate": bool(negate),
            "occupied_thresh": occ_th, "free_thresh": free_th, "origin_yaw": float(origin[2]),
            "harm_layer": None if layer is None else str(path.parent / layer)}
    return ThreatMap(harm, obstacles if obstacles.any() else None, resolution=resolution,
                     origin=(float(origin[0]), float(origin[1])), name=str(path), meta=meta)


def _read_harm_layer(path: Path, layer, shape) -> np.ndarray:
    if not isinstance(layer, str) or not layer.strip():
        raise MapError(f"{path}: 'harm' must be a file name ({_or_list(_HARM_SUFFIXES)}), got {layer!r}")
    lp = Path(layer) if os.path.isabs(layer) else path.parent / layer
    if lp.suffix.lower() not in _HARM_SUFFIXES:
        raise MapError(f"{path}: 'harm' layer {layer!r} must be a {_or_list(_HARM_SUFFIXES)} file")
    check_input_file(lp)
    harm = _reading(lp, _FORMATS[lp.suffix.lower()].read_harm)
    if harm.shape != tuple(shape):
        raise MapError(f"{path}: 'harm' layer {layer!r} is {_shape(harm.shape)}, the image is {_shape(shape)}")
    # validate here so the error names the layer file, not the YAML
    ThreatMap(harm, name=str(lp))
    return harm


def _shape(s) -> str:
    return "x".join(str(v) for v in s) if len(s) else "a scalar"


def _save_ros_yaml(tmap: ThreatMap, path: Path) -> None:
    import yaml

    harm = np.asarray(tmap.harm, dtype=np.float64)
    obstacles = np.zeros(harm.shape, bool) if tmap.obstacles is None else np.asarray(tmap.obstacles, bool)
    percent = np.rint(harm * 100.0)
    pix = np.where(obstacles, 255, percent).astype(np.uint8)
    exact = bool(np.all(np.where(obstacles, harm == 0.0, percent / 100.0 == harm)))
    image_name = path.stem + ".png"
    doc = {
        "image": image_name,
        "mode": "raw",
        "resolution": float(tmap.resolution),
        "origin": [float(tmap.origin[0]), float(tmap.origin[1]), float(tmap.meta.get("origin_yaw", 0.0))],
        "negate": 0,
        "occupied_thresh": _SAVE_OCCUPIED,
        "free_thresh": _SAVE_FREE,
    }
    if not exact:
        layer = path.stem + "_harm.npy"
        doc["harm"] = layer
        atomic_write(path.parent / layer, lambda p: _write_npy(harm, p))
    atomic_write(path.parent / image_name, lambda p: _write_png(pix, p))
    text = "# ROS map_server map written by sraf (raw mode: pixel 0-100 = harm in percent, 255 = obstacle)\n"
    text += yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


# ----------------------------------------------------------------------------- writers of harm-only formats


def _write_csv(harm: np.ndarray, p: Path) -> None:
    np.savetxt(p, harm, delimiter=",", fmt="%.17g")


def _write_npy(harm: np.ndarray, p: Path) -> None:
    with open(p, "wb") as f:  # np.save given a name not ending in ".npy" (e.g. "M.NPY") writes another file
        np.save(f, harm, allow_pickle=False)


def _pixels16(harm: np.ndarray) -> np.ndarray:
    return np.rint(harm * 65535.0).astype(np.uint16)


def _write_png16(harm: np.ndarray, p: Path) -> None:
    _write_png(_pixels16(harm), p)


def _write_pgm16(harm: np.ndarray, p: Path) -> None:
    values = _pixels16(harm)
    h, w = values.shape
    p.write_bytes(f"P5\n{w} {h}\n65535\n".encode() + values.astype(">u2").tobytes())


def _write_png(array: np.ndarray, p: Path) -> None:
    from PIL import Image

    Image.fromarray(array).save(p, format="PNG")


# ----------------------------------------------------------------------------- the formats


@dataclass(frozen=True)
class _MapFormat:
    """How one file format is read (``read(path) -> ThreatMap``) and written (``write(tmap, path)``, atomically)."""

    read: Callable[[Path], ThreatMap]
    write: Callable[[ThreatMap, Path], None]
    #: formats that hold harm only: the bare array (what a ROS YAML's ``harm`` layer reads)
    read_harm: Callable[[Path], np.ndarray] | None = None


def _harm_only(read_harm, write_harm) -> _MapFormat:
    """A format that holds a harm array and nothing else (no obstacles, resolution or origin)."""
    def write(tmap: ThreatMap, path: Path) -> None:
        if tmap.obstacles is not None and tmap.obstacles.any():
            raise MapError(f"{path}: {path.suffix} holds harm only and this map has obstacles; save it as .yaml")
        harm = np.asarray(tmap.harm, dtype=np.float64)
        atomic_write(path, lambda p: write_harm(harm, p))

    return _MapFormat(read=lambda path: _harm_map(read_harm(path), str(path)), write=write, read_harm=read_harm)


def _harm_map(harm: np.ndarray, name: str):
    # a (T, H, W) array is a map stack, one map per step (docs/model.md section 5.2)
    return as_map_stack(harm, name=name) if np.ndim(harm) == 3 else ThreatMap(harm, name=name)


_ROS_YAML = _MapFormat(read=_read_ros_yaml, write=_save_ros_yaml)


def _read_raster(path: Path) -> ThreatMap:
    from .raster import read_raster_map
    return read_raster_map(path)


def _save_raster(tmap: ThreatMap, path: Path) -> None:
    from .raster import save_raster_map
    save_raster_map(tmap, path)


#: georeferenced rasters (rasterio, the ``geo`` extra; :mod:`sraf.formats.raster`)
_RASTER = _MapFormat(read=_read_raster, write=_save_raster)

#: every map format, by extension: a new format is one more entry here
_FORMATS: dict[str, _MapFormat] = {
    ".csv": _harm_only(_read_csv, _write_csv),
    ".npy": _harm_only(_read_npy, _write_npy),
    ".png": _harm_only(_read_gray_harm, _write_png16),
    ".pgm": _harm_only(_read_pgm_harm, _write_pgm16),
    ".yaml": _ROS_YAML,
    ".yml": _ROS_YAML,
    ".map": _MapFormat(read=_read_movingai, write=_write_movingai),
    # GeoTIFF and the other single-band rasters rasterio reads (kept in step with raster.RASTER_SUFFIXES)
    **dict.fromkeys((".tif", ".tiff", ".vrt", ".asc", ".img", ".hgt", ".jp2", ".nc", ".grd", ".bil", ".dem"), _RASTER),
}
#: extensions :func:`load_map` and :func:`save_map` understand
MAP_SUFFIXES = tuple(_FORMATS)
_HARM_SUFFIXES = tuple(s for s, f in _FORMATS.items() if f.read_harm is not None)


def _or_list(items) -> str:
    return ", ".join(items[:-1]) + " or " + items[-1]


def _format(path: Path) -> _MapFormat:
    suffix = path.suffix.lower()
    if suffix not in _FORMATS:
        raise MapError(f"{path}: unknown map format {suffix or '(no extension)'!r}; use one of {', '.join(MAP_SUFFIXES)}")
    return _FORMATS[suffix]


#: file types that are not regular files, by what ``stat`` says (a FIFO would block a reader forever)
_SPECIAL_FILES = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISSOCK, "a socket"),
                  (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"))


def check_input_file(path, what: str = "map file", error: type[SrafError] = MapError) -> Path:
    """``path`` as a Path if it is a regular file; else ``error`` naming it and what it is.

    Only ``stat`` is called: nothing is opened, so a named pipe, socket or
    device given as an input is refused instead of blocking the reader.  Every
    input file (maps and their layers, scenarios, sweep configurations) goes
    through here before it is read.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(mode):
        raise error(f"{path}: is a directory, not a {what}")
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _SPECIAL_FILES if test(mode)), "a special file")
        raise error(f"{path}: is {kind}, not a regular file; a {what} must be a regular file")
    return path


def _reading(path: Path, read):
    """``read(path)``, with the operating system's failures as one-line MapErrors naming the file."""
    try:
        return read(path)
    except OSError as exc:
        raise MapError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except MemoryError:
        raise MapError(f"{path}: too large to load: ran out of memory ({format_bytes(memory.available_memory())} "
                       "available); use a smaller map") from None


# ----------------------------------------------------------------------------- public API


def load_map(path) -> ThreatMap:
    """Load a threat map from ``.csv``, ``.npy``, ``.png``, ``.pgm`` or a ROS ``.yaml``.

    Parameters
    ----------
    path : str or Path
        The map file; its extension picks the format (see the module docstring
        and ``docs/maps.md``).

    Returns
    -------
    ThreatMap
        Named after the file; ROS maps keep their ``resolution``, ``origin``
        and obstacles (``meta`` holds the mode, thresholds and origin yaw).

    Raises
    ------
    MapError
        One line naming the file and what is wrong.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.csv"
    >>> _ = p.write_text("0,0.5\\n0.25,1\\n")
    >>> load_map(p).harm.tolist()
    [[0.0, 0.5], [0.25, 1.0]]
    """
    path = Path(path)
    check_input_file(path)  # a missing file is named as missing before its extension is judged
    return _reading(path, _format(path).read)


def save_map(tmap: ThreatMap, path) -> None:
    """Save a map as ``.csv``, ``.npy``, ``.png``, ``.pgm`` or ROS ``.yaml`` (atomically).

    - ``.csv`` keeps every digit (``%.17g``); ``.npy`` is the float64 array.
    - ``.png`` and ``.pgm`` are 16-bit grayscale, ``pixel = round(harm * 65535)``.
    - ``.yaml`` writes the YAML and ``<stem>.png`` beside it in ``raw`` mode:
      ``pixel = round(harm * 100)``, obstacles 255.  If that would lose
      information (harm not a whole percent, or harm under obstacles) the
      exact harm also goes to ``<stem>_harm.npy``, named by the YAML's ``harm``
      key, so the map loads back exactly.

    The first four hold harm only: a map with obstacles must be saved as ``.yaml``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> m = ThreatMap([[0.0, 0.25], [0.5, 1.0]], resolution=0.5, origin=(2.0, -1.0))
    >>> save_map(m, d / "m.yaml")
    >>> back = load_map(d / "m.yaml")
    >>> back.harm.tolist(), back.resolution, back.origin
    ([[0.0, 0.25], [0.5, 1.0]], 0.5, (2.0, -1.0))
    """
    path = Path(path)
    _format(path).write(tmap, path)


# ----------------------------------------------------------------------------- world coordinates


def cell_to_world(tmap: ThreatMap, r, c):
    """World ``(x, y)`` of the centre of cell ``(r, c)`` (scalars or arrays), in the map's CRS.

    The map's :class:`~sraf.model.maps.Transform` (docs/model.md §6.1) maps cells to the world; a
    ROS map's is north-up: its ``origin`` is the world position of its lower-left corner (as in ROS
    map_server), x to the right, y up, and a cell is ``resolution`` metres wide.  The origin's yaw
    is ignored, as by most of ROS.

    Examples
    --------
    >>> m = ThreatMap([[0.0] * 4] * 3, resolution=0.5, origin=(10.0, 20.0))
    >>> cell_to_world(m, 2, 0)   # bottom-left cell
    (10.25, 20.25)
    >>> cell_to_world(m, 0, 3)   # top-right cell
    (11.75, 21.25)
    """
    x, y = getattr(tmap, "first", tmap).cell_centres(r, c)
    if x.ndim == 0 and y.ndim == 0:
        return float(x), float(y)
    return x, y


def world_to_cell(tmap: ThreatMap, x, y):
    """Cell ``(r, c)`` that contains world point ``(x, y)`` (scalars or arrays).

    The inverse of :func:`cell_to_world`.  A point on the boundary between two
    cells belongs to the cell beyond it from the corner the transform is kept
    at (:meth:`sraf.model.maps.Transform.cells`; on a ROS map: the cell above
    it and to its right in the world).

    Raises
    ------
    MapError
        If a point is off the map.

    Examples
    --------
    >>> m = ThreatMap([[0.0] * 4] * 3, resolution=0.5, origin=(10.0, 20.0))
    >>> world_to_cell(m, 10.3, 20.1)
    (2, 0)
    >>> world_to_cell(m, *cell_to_world(m, 1, 2))
    (1, 2)
    """
    tmap = getattr(tmap, "first", tmap)
    h, w = tmap.shape
    xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    rows, cols = tmap.transform.cells(xa, ya)
    outside = ~((cols >= 0) & (cols < w) & (rows >= 0) & (rows < h))
    if outside.any():
        i = tuple(np.argwhere(outside)[0])
        raise MapError(f"{tmap.name}: world point ({xa[i]:g}, {ya[i]:g}) is off the map ({tmap._bounds_text()})")
    r = rows.astype(np.int64)
    c = cols.astype(np.int64)
    if r.ndim == 0 and c.ndim == 0:
        return int(r), int(c)
    return r, c


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0][:160]
