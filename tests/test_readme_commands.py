"""Every command shown in README.md and docs/*.md runs as written from the repository root.

The convention (docs/DEVELOPING.md, "Examples in the documentation"): a fenced ``sh`` block
holds shell commands, one per line (``#`` comments, a trailing ``\\`` continues the line);
a fenced ``python`` block is a script; both run from the repository root. A block whose
info string carries ``norun`` (``sh norun``) is shown only; ``text`` blocks are synopses.

Each command runs in a scratch directory holding a copy of ``examples/`` (so ``-o
report.html`` and friends do not write into the checkout), with ``kinrel`` and ``python``
on ``PATH`` meaning this interpreter and this source tree, and must exit 0 without a
traceback. The docs and user-facing data must never point outside the repository.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import kinrel

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "examples").glob("*/README.md"))]
FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})(.*)$")

pytestmark = pytest.mark.slow  # some thirty processes, each loading Numba kernels


def fenced_blocks(path: Path):
    """(info words, first line number, body lines) of every fenced block of a Markdown file."""
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, info, start = m.group(2), m.group(3).split(), i + 1
        j = start
        while j < len(lines) and not (lines[j].strip().startswith(fence) and lines[j].strip().strip(fence[0]) == ""):
            j += 1
        if j == len(lines):
            raise AssertionError(f"{path.name}:{start}: unclosed code fence")
        yield info, start, lines[start:j]
        i = j + 1


def shell_commands(body: list[str]):
    """(line offset, command) of the commands of a shell block: comments dropped, continuations joined."""
    out, buf, first = [], "", None
    for k, line in enumerate(body):
        text = line.rstrip()
        if not buf and (not text.strip() or text.lstrip().startswith("#")):
            continue
        if first is None:
            first = k
        if text.endswith("\\"):
            buf += text[:-1] + " "
            continue
        out.append((first, buf + text))
        buf, first = "", None
    if buf:
        out.append((first, buf))
    return out


def collect():
    """One case per distinct command (the same line shown in two files runs once, under its first place)."""
    cases, seen = [], set()
    for path in DOCS:
        name = str(path.relative_to(ROOT))
        for info, start, body in fenced_blocks(path):
            if not info or "norun" in info[1:]:
                continue
            lang = info[0]
            if lang == "sh":
                found = [(start + k + 1, cmd) for k, cmd in shell_commands(body)]
            elif lang == "python":
                found = [(start, "\n".join(body))]
            else:
                continue
            for line, code in found:
                key = (lang, re.sub(r"\s+#[^\"']*$", "", code).strip())  # the same command with another comment
                if key not in seen:
                    seen.add(key)
                    cases.append(pytest.param(lang, code, id=f"{name}:{line}"))
    return cases


CASES = collect()


def test_the_docs_show_commands():
    # the collection itself: the README's examples are found (a broken fence parser would skip them all)
    ids = [c.id for c in CASES]
    assert sum(i.startswith("README.md") for i in ids) >= 15, ids
    assert any(i.startswith("docs/measurement.md") for i in ids) and any(i.startswith("docs/kinematics.md") for i in ids)
    kinds = {c.values[0] for c in CASES}
    assert kinds == {"sh", "python"}


def test_no_block_is_left_unmarked():
    # a fence without a language would be neither run nor declared illustrative
    bare = [f"{p.relative_to(ROOT)}:{start}" for p in DOCS for info, start, _ in fenced_blocks(p) if not info]
    assert not bare, f"fenced blocks without a language (use text, sh, python, sh norun, ...): {bare}"


def test_nothing_points_outside_the_repository():
    bad = []
    files = [*DOCS, *sorted((ROOT / "examples").rglob("*"))]
    for f in files:
        if not f.is_file() or f.suffix not in {".md", ".toml", ".csv", ".txt", ".py", ".urdf"}:
            continue
        text = f.read_text(encoding="utf-8", errors="replace")
        for n, line in enumerate(text.splitlines(), 1):
            if "../shared" in line or "shared/REFERENCE" in line or "shared/datasets" in line:
                bad.append(f"{f.relative_to(ROOT)}:{n}")
    # user-facing strings of the package: no REFERENCE.md outside comments
    for f in sorted((ROOT / "src" / "kinrel").rglob("*.py")):
        for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            if ("REFERENCE.md" in line and not line.lstrip().startswith("#")) or "shared/" in line:
                bad.append(f"{f.relative_to(ROOT)}:{n}")
    assert not bad, f"references outside the repository: {bad}"


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    """A scratch 'repository root' (a copy of examples/) and an environment whose kinrel is this tree."""
    root = tmp_path_factory.mktemp("fresh_clone")
    shutil.copytree(ROOT / "examples", root / "examples")
    bin_dir = root / ".bin"
    bin_dir.mkdir()
    (bin_dir / "kinrel").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m kinrel.cli "$@"\n')
    (bin_dir / "python").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    env = dict(os.environ)
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    src = str(Path(kinrel.__file__).resolve().parents[1])
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["MPLBACKEND"] = "Agg"
    return root, env


@pytest.mark.parametrize("kind, code", CASES)
def test_command_runs_from_the_repository_root(kind, code, scratch):
    root, env = scratch
    if kind == "sh":
        assert "../" not in code, "a documented command must not reach outside the repository"
        argv = ["bash", "-e", "-o", "pipefail", "-c", code]
    else:
        argv = [sys.executable, "-c", code]
    proc = subprocess.run(argv, cwd=root, env=env, capture_output=True, text=True, timeout=600)
    tail = (proc.stdout[-1500:] + "\n--- stderr ---\n" + proc.stderr[-3000:])
    assert proc.returncode == 0, f"exit {proc.returncode}: {code}\n{tail}"
    assert "Traceback (most recent call last)" not in proc.stderr, tail
