"""docs/tutorial.md cannot rot: every code block in it runs, in order, in one namespace (Python) or a
shell (bash, with ``suspension`` as this interpreter's console script), in a fresh directory."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"


def blocks() -> list[tuple[str, str]]:
    return re.findall(r"```(python|bash)\n(.*?)```", DOC.read_text(), flags=re.S)


def test_the_tutorial_has_code():
    kinds = [k for k, _ in blocks()]
    assert kinds.count("python") >= 4 and kinds.count("bash") >= 2


def expected_prints(code: str) -> list[str]:
    """What the comments of a block's print lines say it prints: the text before the first ':' of
    ``print(...)  # 0.81: below the passive car`` (prose comments, starting with "the", are not values)."""
    out = []
    for line in code.splitlines():
        m = re.match(r"\s*print\(.*\)\s+#\s*(.*)$", line)
        if m and not m.group(1).startswith("the "):
            out.append(m.group(1).split(":")[0].split(" (")[0].replace("...", "").strip())
    return out


def check_prints(code: str, printed: str, where: str) -> None:
    """Each value a comment promises is the start of a printed line, in order."""
    lines = printed.splitlines()
    k = 0
    for want in expected_prints(code):
        while k < len(lines) and not lines[k].startswith(want):
            k += 1
        assert k < len(lines), f"{where}: the comment says {want!r}; it printed {printed!r}"
        k += 1


def test_every_block_of_the_tutorial_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    ns: dict = {"__name__": "tutorial"}
    for i, (kind, code) in enumerate(blocks()):
        if kind == "python":
            capsys.readouterr()
            exec(compile(code, f"{DOC.name} block {i}", "exec"), ns)
            check_prints(code, capsys.readouterr().out, f"{DOC.name} block {i}")
            continue
        for line in code.strip().splitlines():
            args = shlex.split(line)
            assert args[0] == "suspension", line
            p = subprocess.run(
                [sys.executable, "-m", "suspension", *args[1:]],
                capture_output=True,
                text=True,
                timeout=600,
                env=dict(os.environ),
            )
            assert p.returncode == 0, (line, p.stderr)
            assert "Traceback" not in p.stderr
    for f in ("wirtinger-5ms.json", "design.json", "bump.png", "mc.png", "mc-c20/manifest.json", "tradeoff.png"):
        assert (tmp_path / f).exists(), f
