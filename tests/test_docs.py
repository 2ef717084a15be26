"""README.md and docs/*.md run as written: every Python block, every command line, and the figures they quote.

* Every ```python block of a document runs, the blocks of one file in order in one namespace, from
  a temporary directory holding a copy of ``examples/`` (so ``examples/...`` resolves and every
  output lands there, never in the repository).
* Every command line of a shell block (```bash / ```sh / ```shell / ```console, and the ``sraf``
  lines of untagged blocks) of docs/*.md runs from such a directory, in order.  README.md's
  ``sraf`` commands are run by ``tests/test_readme.py``; its Quick start (``python3.11 -m venv``
  ...) is run by CI itself.  A few commands cannot or should not run here; each is named in
  :data:`PARSE_ONLY` (checked by the CLI's own parser without running) or :data:`NOT_SRAF` (why),
  and :data:`SLOW` runs only with ``SRAF_SLOW_DOCS=1``.
* Figures the README quotes from a command (survivals, steps) are recomputed and compared.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import sraf

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
_SHELL = ("bash", "sh", "shell", "console")
SLOW_OK = os.environ.get("SRAF_SLOW_DOCS") == "1"

#: commands only checked by ``sraf``'s own parser: they need what a test machine has not
PARSE_ONLY = {
    "sraf experiment examples/sweep.toml --scheduler tcp://head-node:8786": "needs a Dask cluster at head-node",
}
#: commands that are not sraf's and are not run here, with the reason
NOT_SRAF = {
    "pip install": "installs packages",
    "ros2 ": "needs ROS 2",
    "sqlite3 ": "needs the sqlite3 program",
    "python3.11 -m venv": "the Quick start: CI runs it itself",
}
#: long runs (IR-SIM replays of the whole paper experiment, a Dask cluster): only with SRAF_SLOW_DOCS=1
SLOW = {
    "sraf reproduce --out results/ --seed 0": "the paper's experiment with IR-SIM replays (about 20 s)",
    "sraf experiment examples/sweep.toml --db dask.sqlite --scheduler local --workers 2": "starts a Dask cluster",
    "reproduce(\"results\", seed=0, runs=10, simulate=True": "the paper's experiment with IR-SIM replays",
}
#: single lines of Python blocks that drive IR-SIM (tens of seconds): dropped unless SRAF_SLOW_DOCS=1 (the
#: same replay runs from the command line in docs/evaluation.md's shell block)
SLOW_LINES = {
    "replay(res, m, kinematics=\"omni\", gif=\"replay.gif\")": "an IR-SIM replay",
}


def fenced_blocks(path: Path) -> list[tuple[str, int, str]]:
    """``(info string, first line number, text)`` of each fenced code block of a Markdown file."""
    blocks, current, lang, start = [], None, "", 0
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if line.startswith("```"):
            if current is None:
                current, lang, start = [], line[3:].strip(), n + 1
            else:
                blocks.append((lang, start, "\n".join(current)))
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def python_blocks(path: Path) -> list[tuple[int, str]]:
    return [(n, text) for lang, n, text in fenced_blocks(path) if lang == "python"]


def command_lines(path: Path) -> list[str]:
    """The command lines of a file's shell blocks (continuations joined, comments and blank lines dropped)."""
    found = []
    for lang, _, text in fenced_blocks(path):
        if lang not in _SHELL and lang != "":
            continue
        for line in text.replace("\\\n", " ").splitlines():
            line = " ".join(shlex.split(line, comments=True)) if lang in _SHELL or line.startswith("sraf ") else ""
            if line and (lang in _SHELL or line.startswith("sraf ")):
                found.append(line)
    return found


def _workdir(tmp_path: Path) -> Path:
    """A directory holding a copy of the repository's examples/, as the docs' relative paths expect."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples",
                    ignore=shutil.ignore_patterns("*.sqlite", "*.sqlite-*"))
    return tmp_path


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(Path(sraf.__file__).resolve().parents[1]), MPLBACKEND="Agg")


def _sraf(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``sraf ARGV`` run from ``cwd``; ``... > FILE`` writes stdout to FILE as a shell would.

    In this process (``sraf.cli.main``, what the console script calls): a process per command
    would cost a start-up each, and tests/test_readme.py already runs the README's commands as a
    user's shell does, each in its own process.
    """
    from sraf.cli import main

    argv, out = (argv[:-2], argv[-1]) if len(argv) > 2 and argv[-2] == ">" else (argv, None)
    stdout, stderr, here = io.StringIO(), io.StringIO(), os.getcwd()
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main(argv[1:])
    finally:
        os.chdir(here)
    if out is not None and code == 0:
        (cwd / out).write_text(stdout.getvalue(), encoding="utf-8")
    return subprocess.CompletedProcess(argv, code, stdout.getvalue(), stderr.getvalue())


def _reason_not_run(line: str) -> str | None:
    for prefix, why in {**NOT_SRAF, **PARSE_ONLY}.items():
        if line.startswith(prefix):
            return why
    if not SLOW_OK:
        for prefix, why in SLOW.items():
            if line.startswith(prefix):
                return why
    return None


def test_the_lists_of_commands_not_run_name_commands_the_docs_show():
    """Every exception above is a command some document shows (no stale entry hides a new command)."""
    lines = [line for doc in (README, *DOCS) for line in command_lines(doc)]
    code = "\n".join(text for doc in (README, *DOCS) for _, text in python_blocks(doc))
    for prefix in (*NOT_SRAF, *PARSE_ONLY, *SLOW, *SLOW_LINES):
        assert any(line.startswith(prefix) for line in lines) or prefix in code, prefix


def test_every_readme_command_line_is_run_somewhere():
    """README.md's shell lines are ``sraf`` commands (run by tests/test_readme.py) or the Quick start (CI)."""
    from test_readme import shell_commands

    lines = command_lines(README)
    sraf_lines = [line for line in lines if line.startswith("sraf ")]
    assert len(sraf_lines) == len(shell_commands(README))
    assert all(_reason_not_run(line) == NOT_SRAF["python3.11 -m venv"] for line in lines if line not in sraf_lines)


def test_every_doc_shows_what_this_file_runs():
    assert len(command_lines(DOCS[0].parent / "time.md")) >= 6
    assert sum(len(python_blocks(doc)) for doc in (README, *DOCS)) >= 15


# ---- Python blocks ------------------------------------------------------------------------------------------

#: commands a document's Python blocks read the output of, shown in a shell block of the same page
_BEFORE = {"ros.md": [["sraf", "plan", "examples/warehouse.toml", "--bag", "warehouse_plan"]]}


@pytest.mark.parametrize("doc", [d for d in (README, *DOCS) if python_blocks(d)], ids=lambda p: p.name)
def test_every_python_block_runs_as_written(doc, tmp_path, monkeypatch):
    """The Python blocks of ``doc``, in order, in one namespace, from a directory with a copy of examples/."""
    work = _workdir(tmp_path)
    for argv in _BEFORE.get(doc.name, []):
        proc = _sraf(argv, work)
        assert proc.returncode == 0, proc.stderr
    monkeypatch.chdir(work)
    namespace: dict = {"__name__": "__main__"}
    for line, text in python_blocks(doc):
        slow = next((why for key, why in SLOW.items() if key in text), None)
        if slow and not SLOW_OK:
            continue  # opt-in: SRAF_SLOW_DOCS=1
        if not SLOW_OK:
            text = "\n".join(row for row in text.splitlines() if not any(key in row for key in SLOW_LINES))
        for module in re.findall(r"^\s*import (pandas)\b", text, flags=re.M):
            pytest.importorskip(module)
        code = compile(textwrap.dedent(text), f"{doc.name}:{line}", "exec")
        with contextlib.redirect_stdout(io.StringIO()):
            exec(code, namespace)  # noqa: S102 - the documentation's own code


# ---- command lines ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("doc", [d for d in DOCS if command_lines(d)], ids=lambda p: p.name)
def test_every_command_line_runs_as_written(doc, tmp_path):
    """Each command line of ``doc``'s shell blocks, in order, exits 0 from a directory with a copy of examples/."""
    from sraf.cli import build_parser

    work = _workdir(tmp_path)
    ran = 0
    for line in command_lines(doc):
        argv = shlex.split(line)
        why = _reason_not_run(line)
        if why is not None:
            if line.startswith("sraf "):  # not run, but it must still be a valid command line
                build_parser(argv[1]).parse_args(argv[1:] if argv[-2:-1] != [">"] else argv[1:-2])
            continue
        if argv[0] == "python" and argv[1].startswith("examples/"):  # a script of the repository's examples/
            proc = subprocess.run([sys.executable, *argv[1:]], cwd=work, env=_env(), capture_output=True, text=True)
            assert proc.returncode == 0, f"{doc.name}: {line}\n{proc.stderr}"
            continue
        assert argv[0] == "sraf", f"{doc.name}: a command this test does not know how to run: {line}"
        proc = _sraf(argv, work)
        assert proc.returncode == 0, f"{doc.name}: {line}\n{proc.stderr}"
        assert "Traceback" not in proc.stderr, line
        ran += 1
    assert ran > 0


# ---- figures the text quotes --------------------------------------------------------------------------------

def _plan_json(argv: list[str], cwd: Path) -> dict:
    proc = _sraf(["sraf", *argv, "--json"], cwd)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _rounds_to(value: float, quoted: str) -> bool:
    """``value`` printed with as many significant digits as ``quoted`` reads ``quoted``."""
    digits = len(quoted.replace(".", "").lstrip("0"))
    return f"{value:.{digits}g}" == f"{float(quoted):.{digits}g}"


def _survival(res: dict) -> float:
    return res["team_survival"]


def _best_fixed(res: dict) -> float:
    """The best row of a ``compare --json`` table that is a single formation (not a library ``a+b``)."""
    return max(row["team_survival"] for row in res["table"] if "+" not in row["formation"])


def _library_rigid(res: dict) -> float:
    return next(row["team_survival"] for row in res["table"] if "+" in row["formation"] and row["rotation_step"] == 0)


_CORRIDOR_TABLE = ["compare", "examples/corridor.toml", "--rotation-step", "0,90"]

#: (a phrase of README.md holding the figure, as a regex with one group; the command; what to read of its --json)
README_FIGURES = [
    (r"a column heads at it \((0\.\d+)\)", ["plan", "examples/shield.toml"], _survival),
    (r"shielding σ = 1: a column, survival (0\.\d+)", ["plan", "examples/shield.toml"], _survival),
    (r"the front robot covering the two behind it \((0\.\d+)", ["plan", "examples/shield.toml"], _survival),
    (r"a line hides behind the walls \((0\.\d+)\)", ["plan", "examples/shield.toml", "--shielding", "0"], _survival),
    (r"σ = 0: a line, survival (0\.\d+)", ["plan", "examples/shield.toml", "--shielding", "0"], _survival),
    (r"keeps behind two walls \((0\.\d+)\)", ["plan", "examples/shield.toml", "--shielding", "0"], _survival),
    (r"a library \(column, wedge, line\): (0\.\d+)", ["plan", "examples/corridor.toml"], _survival),
    (r"the library does \((0\.\d+)", ["plan", "examples/corridor.toml"], _survival),
    (r"the best of them, a column, gets (0\.\d+)", _CORRIDOR_TABLE, _best_fixed),
    (r"(0\.\d+) without rotation", _CORRIDOR_TABLE, _library_rigid),
    (r"while the guard passes: (0\.\d+)", ["plan", "examples/patrol.toml"], _survival),
    (r"the best plan that never waits: (0\.\d+)", ["plan", "examples/patrol.toml", "--no-wait"], _survival),
]
#: the same for docs/time.md
TIME_FIGURES = [
    (r"survival (0\.\d+) in \d+ steps", ["plan", "examples/patrol.toml"], _survival),
    (r"survival 0\.\d+ in (\d+) steps", ["plan", "examples/patrol.toml"], lambda res: res["steps"]),
    (r"without waiting the best is (0\.\d+)", ["plan", "examples/patrol.toml", "--no-wait"], _survival),
]


@pytest.mark.parametrize(("doc", "figures"), [(README, README_FIGURES), (ROOT / "docs" / "time.md", TIME_FIGURES)],
                         ids=["README.md", "time.md"])
def test_the_figures_the_docs_quote_are_what_the_commands_give(doc, figures, tmp_path):
    """Each survival (or step count) a document quotes next to a command is what that command computes today."""
    text = " ".join(doc.read_text(encoding="utf-8").split())
    work = _workdir(tmp_path)
    cache: dict = {}
    for phrase, argv, pick in figures:
        found = re.search(phrase, text)
        assert found, f"{doc.name} no longer says {phrase!r}"
        if tuple(argv) not in cache:
            cache[tuple(argv)] = _plan_json(argv, work)
        value = pick(cache[tuple(argv)])
        quoted = found.group(1)
        ok = value == int(quoted) if quoted.isdigit() else _rounds_to(value, quoted)
        assert ok, f"{doc.name} quotes {quoted}; `sraf {shlex.join(argv)} --json` gives {value:.6g}"


def test_the_patrol_plan_waits_as_many_steps_as_the_docs_say(tmp_path):
    """README and docs/time.md: the safest plan on examples/patrol.toml waits 6 steps in the bunker."""
    res = _plan_json(["plan", "examples/patrol.toml"], _workdir(tmp_path))
    poses = [tuple(p) for p in res["poses"]]
    waits = sum(a == b for a, b in zip(poses, poses[1:]))
    for doc, phrase in ((README, r"waits (\d+) steps in the bunker"), (ROOT / "docs" / "time.md", r"waits (\d+) steps")):
        found = re.search(phrase, doc.read_text(encoding="utf-8"))
        assert found and int(found.group(1)) == waits, (doc.name, waits)


# ---- docs/model.md §5.4: the reshape move set ------------------------------------------------------------------

def test_reshape_moves_skip_exactly_the_layers_with_the_current_offsets():
    """docs/model.md §5.4 and the README: no reshape move into a layer whose offsets equal the current one.

    For 2 robots a line turned 90° is a column; for 3 it is not (robot 0 stands in the middle), so
    reshaping between them is a real move, while the custom shape ``0,0;-1,0;1,0`` coincides with it.
    """
    from sraf.model.lattice import build_lattice

    tmap = sraf.ThreatMap(__import__("numpy").zeros((7, 7)))

    def reshape_targets(shape, other, robots):
        f = sraf.make_formation(shape, robots=robots, rotation_step=90)
        g = sraf.make_formation(other, robots=robots, rotation_step=90) if isinstance(other, str) else \
            sraf.make_formation(other, rotation_step=90)
        lat = build_lattice(tmap, f, reshape=(g,))
        layers = [f.layers[j] for j in f.order] + [g.layers[j] for j in g.order]
        pairs = {(m.src, m.dst) for m in lat.moves if m.reshape}
        same = {(a, b) for a in range(len(layers)) for b in range(len(layers))
                if lat.shape_of[a] != lat.shape_of[b] and layers[a] == layers[b]}
        return pairs, same

    pairs, same = reshape_targets("line", "column", 2)
    assert same and not pairs & same  # 2 robots: the turned line is the column, and no move joins them
    pairs, same = reshape_targets("line", "column", 3)
    assert not same and pairs  # 3 robots: no layer coincides, every pair of layers is a real reshape
    pairs, same = reshape_targets("line", [(0, 0), (-1, 0), (1, 0)], 3)
    assert same and not pairs & same


# ---- run_sweep from a script --------------------------------------------------------------------------------

_SWEEP_SCRIPT = """
from sraf.experiments import parse_config, run_sweep
sweep = parse_config({"maps": [{"generator": "paper", "size": 6, "seeds": [0]}], "formations": ["column"],
                      "models": ["discrete", "continuous"], "robots": 2})
print(run_sweep(sweep, "runs.sqlite", workers=2, show_progress=False).computed)
"""


def test_an_unguarded_sweep_script_is_told_what_to_add(tmp_path):
    """docs/experiments.md's sweep as a script without ``if __name__ == "__main__":``: one line saying to add it.

    The worker processes import the script again; without the guard they ran the sweep again and
    died, and the caller got ``BrokenProcessPool``.  With the guard the same script computes its runs.
    """
    (tmp_path / "bare.py").write_text(_SWEEP_SCRIPT, encoding="utf-8")
    proc = subprocess.run([sys.executable, "bare.py"], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 1
    assert 'if __name__ == "__main__":' in proc.stderr.splitlines()[-1], proc.stderr
    assert "BrokenProcessPool" not in proc.stderr
    assert not (tmp_path / "runs.sqlite").exists()
    guarded = "def main():\n" + textwrap.indent(_SWEEP_SCRIPT, "    ") + '\n\nif __name__ == "__main__":\n    main()\n'
    (tmp_path / "guarded.py").write_text(guarded, encoding="utf-8")
    proc = subprocess.run([sys.executable, "guarded.py"], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["2"]


# ---- citations ----------------------------------------------------------------------------------------------

#: the name of the design notes the model was written from, which the repository does not hold (spelt so
#: that this file does not contain it)
_NOTES = "DESI" + "GN"


def _tracked_text_files() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    files = [ROOT / n for n in names.decode().split("\0") if n.endswith((".py", ".md", ".toml", ".html", ".txt"))]
    return [f for f in files if f.is_file()]


def test_every_citation_of_the_model_names_a_section_docs_model_md_has():
    """A clone cites no design file it lacks, and each ``model.md §N[.M]`` is a section of docs/model.md."""
    model = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    sections = set(re.findall(r"^## (\d)\.", model, flags=re.M)) | set(re.findall(r"^### (\d\.\d) ", model, flags=re.M))
    assert sections >= {"1", "2", "3", "4", "5", "6", "5.1", "5.2", "5.3", "5.4", "5.5", "5.6"}
    cited, stale = set(), []
    for path in _tracked_text_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        if _NOTES in text:
            stale.append(path.relative_to(ROOT).as_posix())
        cited |= set(re.findall(r"model\.md\)? (?:§|section )(\d(?:\.\d)?)\b", text))
    assert not stale, f"cite docs/model.md, not a design file the repository does not hold: {stale}"
    assert cited and cited <= sections, cited - sections
