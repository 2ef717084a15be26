"""A plain `sraf plan` loads only what it uses, so that its start-up stays short (bench B11).

Each check runs in a fresh interpreter: the test process itself has long imported everything.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sraf

SRC = str(Path(sraf.__file__).resolve().parent.parent)

#: what a plain plan never needs: pictures, image files, the simulator, bags, sweeps (Dask,
#: SQLite, process pools), TOML writing, the networkx model of the tests.  scipy and yaml are
#: not listed: numba imports them itself (yaml for its config file, scipy.linalg to check BLAS
#: when it first loads a kernel), whatever sraf does.
NEVER_FOR_A_PLAIN_PLAN = (
    "matplotlib", "PIL", "networkx", "irsim", "rosbags", "dask", "tomli_w", "sqlite3", "multiprocessing",
    "skimage", "imageio",
    # sraf.plot.notebook (what Jupyter shows for results: a registry, no matplotlib) loads with sraf
    "sraf.plot.plans", "sraf.plot.viewer", "sraf.plot.front", "sraf.plot.experiments", "sraf.plot.style",
    "sraf.evaluate", "sraf.experiments", "sraf.formats.rosbag",
    "sraf.search.timed", "sraf.search._timekernel",
    "sraf.cli.front", "sraf.cli.compare", "sraf.cli.demo", "sraf.cli.simulate", "sraf.cli.reproduce",
    "sraf.cli.experiment", "sraf.cli.view", "sraf.cli.compile",
)

CHILD = """
import json, sys
{body}
print(json.dumps(sorted(sys.modules)), file=sys.stderr)
"""


def _modules_after(body: str, tmp_path: Path) -> tuple[set, subprocess.CompletedProcess]:
    """Run ``body`` in a fresh interpreter; the modules it left loaded, and the process."""
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", CHILD.format(body=body)], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stderr.strip().splitlines()[-1])), proc


def _loaded(modules: set, name: str) -> bool:
    return name in modules or any(m.startswith(name + ".") for m in modules)


@pytest.fixture
def map_csv(tmp_path):
    path = tmp_path / "map.csv"
    np.savetxt(path, sraf.paper_environment(1).harm, delimiter=",")
    return path


def test_plain_plan_imports_nothing_it_does_not_use(map_csv, tmp_path):
    body = ("from sraf.cli import main\n"
            f"rc = main(['plan', '--map', {str(map_csv)!r}, '--json'])\n"
            "assert rc == 0, rc")
    modules, proc = _modules_after(body, tmp_path)
    # the plan ran, and the check sees its modules (else an empty list would pass)
    result = json.loads(proc.stdout)
    assert 0 < result["objective"] <= 1
    assert {"numba", "sraf.cli.plan", "sraf.search.planner", "sraf.formats.scenario"} <= modules
    assert [name for name in NEVER_FOR_A_PLAIN_PLAN if _loaded(modules, name)] == []


def test_plain_plan_gives_the_library_s_plan(map_csv, tmp_path):
    # building only the command's parser changes nothing of the plan
    body = ("from sraf.cli import main\n"
            f"main(['plan', '--map', {str(map_csv)!r}, '--json'])")
    _, proc = _modules_after(body, tmp_path)
    res = sraf.plan(np.loadtxt(map_csv, delimiter=","))
    got = json.loads(proc.stdout)
    assert [tuple(p) for p in got["poses"]] == [tuple(int(v) for v in p) for p in res.poses]
    assert got["log_objective"] == res.log_objective


def test_import_sraf_leaves_the_plans_over_time_unloaded_until_used(tmp_path):
    # sraf.plan loads the planner (import sraf alone loads no numpy: the CLI's Ctrl-C handler comes first)
    modules, _ = _modules_after("import sraf\nassert callable(sraf.plan)", tmp_path)
    assert "sraf.search.planner" in modules
    assert not _loaded(modules, "sraf.search.timed") and not _loaded(modules, "sraf.search._timekernel")
    modules, _ = _modules_after("import sraf\nassert callable(sraf.front)", tmp_path)
    assert "sraf.search.timed" in modules


def test_lazy_names_are_the_real_ones():
    from sraf.search import timed

    assert sraf.front is timed.front and sraf.Front is timed.Front and sraf.FrontPoint is timed.FrontPoint
    from sraf import Front, front

    assert front is timed.front and Front is timed.Front
    assert {"front", "Front", "FrontPoint", "plan"} <= set(dir(sraf))
    assert set(sraf.__all__) <= set(dir(sraf))
    with pytest.raises(AttributeError, match="no_such_name"):
        sraf.no_such_name  # noqa: B018


def test_help_and_errors_still_see_every_command(capsys):
    from sraf.cli import COMMANDS, main

    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert all(name in text for name in COMMANDS)
    assert main(["plna"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice" in err and all(name in err for name in COMMANDS)
    with pytest.raises(SystemExit):
        main(["front", "--help"])
    assert "--horizon" in capsys.readouterr().out
