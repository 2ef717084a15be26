"""The commands the README and docs/*.md show work as written, from the root of a fresh copy of the repository."""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import sraf

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
#: the info strings of the code blocks that hold shell commands (untagged blocks too)
_SHELL = ("", "bash", "sh", "shell", "console")


def _blocks(text: str) -> list[str]:
    """The contents of a Markdown text's fenced code blocks whose language is a shell (or none)."""
    blocks, current, lang = [], None, ""
    for line in text.splitlines():
        if line.startswith("```"):
            if current is None:
                current, lang = [], line[3:].strip()
            else:
                if lang in _SHELL:
                    blocks.append("\n".join(current))
                current = None
        elif current is not None:
            current.append(line)
    return blocks


def shell_commands(path: Path) -> list[list[str]]:
    """The ``sraf ...`` commands of a Markdown file's shell blocks, in order, as argv (comments dropped)."""
    found = []
    for block in _blocks(path.read_text(encoding="utf-8")):
        for line in block.replace("\\\n", " ").splitlines():
            if line.startswith("sraf "):
                found.append(shlex.split(line, comments=True))
    return found


def example_scripts(path: Path) -> list[list[str]]:
    """The ``python examples/...`` lines of a Markdown file's shell blocks (a script of the repository's examples/)."""
    found = []
    for block in _blocks(path.read_text(encoding="utf-8")):
        for line in block.replace("\\\n", " ").splitlines():
            if line.startswith("python examples/"):
                found.append(shlex.split(line, comments=True))
    return found


def _tracked_copy(dest: Path) -> Path:
    """The files git tracks in this checkout, copied to ``dest`` (what a fresh clone holds)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    for name in filter(None, names.decode().split("\0")):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


def test_the_readme_shows_its_commands():
    cmds = shell_commands(ROOT / "README.md")
    assert len(cmds) >= 20
    assert {argv[1] for argv in cmds} >= {"plan", "compare", "simulate", "reproduce", "experiment"}


def test_every_readme_command_runs_as_written_in_a_fresh_copy(tmp_path):
    """Each ``sraf`` command of README.md, in order, exits 0 from the root of a copy of the tracked files.

    The commands run the sraf under test (``python -m sraf.cli``) in their own process, as a user's shell
    would; the slowest is ``sraf reproduce --out results/ --seed 0`` (about 8 s).
    """
    repo = _tracked_copy(tmp_path / "repo")
    env = dict(os.environ, PYTHONPATH=str(Path(sraf.__file__).resolve().parents[1]))
    for argv in example_scripts(ROOT / "README.md"):  # first, as the README says (the Jacksboro GeoTIFF)
        proc = subprocess.run([sys.executable, *argv[1:]], cwd=repo, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"{shlex.join(argv)}\n{proc.stderr}"
    for argv in shell_commands(ROOT / "README.md"):
        # "sraf ... > FILE" writes the command's output to FILE, as the shell would
        argv, out = (argv[:-2], argv[-1]) if len(argv) > 2 and argv[-2] == ">" else (argv, None)
        proc = subprocess.run([sys.executable, "-m", "sraf.cli", *argv[1:]], cwd=repo, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, f"{shlex.join(argv)}\n{proc.stderr}"
        if out is not None:
            (repo / out).write_text(proc.stdout, encoding="utf-8")
        assert "Traceback" not in proc.stderr, shlex.join(argv)
        if argv[1:3] == ["experiment", "examples/sweep.toml"] and "--db" not in argv and "--workers" not in argv:
            # the README says the rerun resumes and computes nothing; it must show that
            assert " 0 computed" in proc.stderr, proc.stderr


def _named_inputs(argv: list[str]) -> list[str]:
    """The input files a command names: ``--map X``, and a positional scenario or sweep ``.toml``."""
    names = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--map"]
    names += [a.split("=", 1)[1] for a in argv if a.startswith("--map=")]
    if len(argv) > 2 and argv[1] in ("plan", "compare", "simulate", "experiment") and argv[2].endswith(".toml"):
        names.append(argv[2])
    return names


@pytest.mark.parametrize("doc", [ROOT / "README.md", *DOCS], ids=lambda p: p.name)
def test_doc_commands_name_files_that_exist(doc):
    """A map or scenario a document's command names is shipped, at that path from the repository root."""
    missing = [(shlex.join(argv), name) for argv in shell_commands(doc) for name in _named_inputs(argv)
               if not (ROOT / name).is_file()]
    assert not missing, missing
