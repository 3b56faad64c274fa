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
        assert (tmp_path / "results" / f).exists(), f
    assert (tmp_path / "results" / "my-family" / "tradeoff.json").exists()
    # run from the checkout's root, it leaves nothing outside results/ (ignored by git)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]


ROOT = DOC.parents[1]
#: Where a documented command or call names a file or directory it writes.
WRITES = [
    r"--out\s+(\S+)",
    r"--(?:plot|csv)\s+(\S+)",
    r"\bout=\"([^\"]+)\"",
    r"\.save\(\"([^\"]+)\"",
    r"savefig\(\"([^\"]+)\"",
]


def _written_paths(text: str) -> list[str]:
    return [m.rstrip("`,;).") for pat in WRITES for m in re.findall(pat, text)]


def test_the_readme_and_the_tutorial_write_only_into_results():
    """The README's and the tutorial's examples keep their outputs inside results/, which git ignores,
    and so does `suspension tradeoff` on its default --out (issue 23: design.json, mc/, tradeoff/
    were left untracked in the checkout)."""
    assert "/results/" in (ROOT / ".gitignore").read_text().splitlines()
    for doc in (ROOT / "README.md", DOC, ROOT / "docs" / "montecarlo.md"):
        paths = _written_paths(doc.read_text())
        assert paths, doc.name
        outside = [p for p in paths if not p.startswith("results/") and p != "results"]
        assert not outside, f"{doc.name} writes outside results/: {outside}"
    import argparse

    from suspension.cli import tradeoff

    p = argparse.ArgumentParser()
    tradeoff._tradeoff_args(p)
    assert p.parse_args([]).out.startswith("results/")
