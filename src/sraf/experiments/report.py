"""A sweep's report: its runs grouped by formation x rotation x model x criteria, as a table, CSV and figure.

A mission sweep (docs/mission.md) also gets ``missions.png``: executed survival against the sensing radius.
When runs planned on georeferenced map files (a raster with a CRS), the report also writes their
paths as ``paths.geojson`` (RFC 7946, lon/lat; docs/model.md §6.1): :func:`paths_geojson`.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..files import atomic_write
from .store import read_runs

__all__ = ["GROUP_BY", "SUMMARY_FIELDS", "Report", "summarise", "report", "paths_geojson"]

GROUP_BY = ("formation", "rotation_step", "model", "team", "path")
SUMMARY_FIELDS = GROUP_BY + ("runs", "errors", "mean_objective", "mean_team_survival", "mean_log_team_survival",
                             "mean_expected_survivors", "mean_metric", "mean_seconds")


@dataclass(frozen=True)
class Report:
    """Summary of a sweep database: one row per formation x rotation x model x criteria, and the text table."""

    rows: tuple[dict, ...]
    text: str
    files: tuple[str, ...] = ()


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return sum(vals) / len(vals) if vals else None


def _harm_label(run: dict) -> str:
    """The harm axes of a run (docs/model.md §5.1: shielding, vulnerabilities, threat set), ``""`` for the paper's model."""
    try:
        s = json.loads(run.get("settings") or "{}")
    except (TypeError, ValueError):
        return ""
    parts = []
    if s.get("threat_set") is not None:
        parts.append(f"threats {s['threat_set']}")
    if s.get("shielding"):
        parts.append(f"shielding {s['shielding']:g}")
    if s.get("vulnerability") is not None:
        parts.append("vulnerability " + ",".join(f"{x:g}" for x in s["vulnerability"]))
    if s.get("mission") is not None:  # docs/mission.md: the executed path's values, one group per radius and policy
        r = s["mission"]["sensing_radius"]
        parts.append(f"mission r={r if isinstance(r, str) else format(r, 'g')}, replan {s['mission']['replan']}")
    return "; ".join(parts)


def summarise(runs: list[dict]) -> list[dict]:
    """Group rows by formation x rotation step x model x team x path; means over the runs without error.

    Runs of a sweep over shielding, vulnerabilities or threat sets are told apart in the
    formation's label (``"column [shielding 1]"``).
    """
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        label = _harm_label(r)
        r = r | {"formation": f"{r['formation']} [{label}]"} if label else r
        groups.setdefault(tuple(r[g] for g in GROUP_BY), []).append(r)
    out = []
    for key in sorted(groups, key=lambda k: tuple(str(x) if not isinstance(x, int) else f"{x:06d}" for x in k)):
        rows = groups[key]
        ok = [r for r in rows if r["error"] is None]
        out.append({
            **dict(zip(GROUP_BY, key)), "runs": len(rows), "errors": len(rows) - len(ok),
            "mean_objective": _mean(r["objective"] for r in ok),
            "mean_team_survival": _mean(r["team_survival"] for r in ok),
            "mean_log_team_survival": _mean(r["log_team_survival"] for r in ok),
            "mean_expected_survivors": _mean(r["expected_survivors"] for r in ok),
            "mean_metric": _mean(r["metric"] for r in ok),
            "mean_seconds": _mean(r["seconds_total"] for r in rows),
        })
    return out


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _table(rows: list[dict]) -> str:
    heads = ("formation", "rot", "model", "team", "path", "runs", "err", "objective", "team surv", "ln surv",
             "survivors", "metric", "s/run")
    cells = [[_fmt(r[f]) for f in SUMMARY_FIELDS] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(heads)]
    lines = ["  ".join(h.ljust(w) if i < 5 else h.rjust(w) for i, (h, w) in enumerate(zip(heads, widths)))]
    for c in cells:
        lines.append("  ".join(x.ljust(w) if i < 5 else x.rjust(w) for i, (x, w) in enumerate(zip(c, widths))))
    return "\n".join(lines) + "\n"


#: the run's columns each path's Feature carries as properties
_PATH_PROPERTIES = ("run_key", "sweep", "map", "formation", "robots", "rotation_step", "model", "team", "path", "seed",
                    "objective", "team_survival", "steps")


def _map_file(run: dict, db: Path) -> Path | None:
    """The map file a run planned on (its ``map`` column: relative to the sweep's config), or None if not found.

    Looked for as given (absolute, or from the working directory), then beside the database.
    """
    try:
        m = json.loads(run.get("settings") or "{}").get("map") or {}
    except (TypeError, ValueError):
        return None
    name = m.get("file") if isinstance(m, dict) else None
    if not isinstance(name, str):
        return None
    for p in (Path(name), db.parent / name):
        if p.is_file():
            return p
    return None


def paths_geojson(db, runs: list[dict] | None = None) -> dict | None:
    """The paths of a sweep's runs on georeferenced map files, as an RFC 7946 FeatureCollection (lon/lat).

    One LineString per run without error that has poses: the cell centres of its anchor robot
    (robot 0, whose cell the ``poses`` column keeps) in lon/lat, with per-vertex ``step`` and the
    run's columns (:data:`_PATH_PROPERTIES`) as properties.  Runs on generated maps, on map files
    without a CRS, or whose file is not found (nor has the sha256 the sweep recorded) are left
    out.  ``None`` when no run is left.
    """
    from ..formats.mapfiles import load_map
    from .config import sha256_file

    db = Path(db)
    runs = read_runs(db) if runs is None else runs
    maps: dict = {}
    features = []
    for run in runs:
        if run.get("error") is not None or not run.get("poses"):
            continue
        path = _map_file(run, db)
        if path is None:
            continue
        key = str(path.resolve())
        if key not in maps:
            want = json.loads(run["settings"])["map"].get("sha256")
            tmap = load_map(path) if want is None or sha256_file(path) == want else None
            maps[key] = tmap if tmap is not None and tmap.crs is not None else None
        tmap = maps[key]
        if tmap is None:
            continue
        poses = json.loads(run["poses"])
        rows = [float(p[1]) for p in poses]
        cols = [float(p[2]) for p in poses]
        lon, lat = tmap.lonlat(*tmap.cell_centres(rows, cols))
        props = {k: run.get(k) for k in _PATH_PROPERTIES} | {"robot": 0, "step": list(range(len(poses)))}
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": "LineString",
                                      "coordinates": [[float(x), float(y)] for x, y in zip(lon, lat)]}})
    if not features:
        return None
    return {"type": "FeatureCollection", "features": features}


def report(db, out=None) -> Report:
    """Summarise a sweep database: a text table, and (with ``out``) ``summary.csv`` and ``summary.png``.

    Parameters
    ----------
    db : path
        A database written by :func:`~sraf.experiments.executors.run_sweep`.
    out : path, optional
        Directory for the files (created if needed); nothing is written without it.  With runs
        on georeferenced map files it also holds ``paths.geojson`` (:func:`paths_geojson`).
    """
    runs = read_runs(db)
    rows = summarise(runs)
    n_err = sum(r["error"] is not None for r in runs)
    text = (f"{db}: {len(runs)} run(s), {n_err} with an error, {len({r['sweep'] for r in runs})} sweep(s)\n"
            + _table(rows))
    files: list[str] = []
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)

        def write_csv(p: Path) -> None:
            with open(p, "w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, fieldnames=SUMMARY_FIELDS, lineterminator="\n")
                w.writeheader()
                w.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)

        atomic_write(out / "summary.csv", write_csv)
        files.append(str(out / "summary.csv"))
        if rows:
            # matplotlib loads only when a figure is written: sweeps and their workers never pay for it
            from ..plot.experiments import save_sweep_figure

            save_sweep_figure(out / "summary.png", rows, f"{Path(db).name}: {len(runs)} runs", runs=runs)
            files.append(str(out / "summary.png"))
        if any(r.get("mission") for r in runs if r["error"] is None):
            from ..plot.experiments import save_mission_figure

            save_mission_figure(out / "missions.png", runs, f"{Path(db).name}: missions")
            files.append(str(out / "missions.png"))
        geo = paths_geojson(db, runs)
        if geo is not None:
            atomic_write(out / "paths.geojson", lambda p: p.write_text(json.dumps(geo) + "\n", encoding="utf-8"))
            files.append(str(out / "paths.geojson"))
    return Report(tuple(rows), text, tuple(files))
