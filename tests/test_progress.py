"""One rule for progress bars (issue 23): the API's monte_carlo and simulate, and the CLI, draw a bar
on stderr only when stderr is a terminal, unless asked (progress=True / --progress; False / --quiet)."""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys

import pytest

from suspension import montecarlo as mc
from suspension.cli.common import show_progress
from suspension.controllers import Passive
from suspension.progress import show_bar

KW = dict(t_end=0.05, chunk_size=2)


class _Tty(io.StringIO):
    """A captured stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def _mc_stderr(monkeypatch, stream, **kw) -> str:
    monkeypatch.setattr(sys, "stderr", stream)
    mc.monte_carlo(Passive(), 4, **KW, **kw)
    monkeypatch.undo()
    return stream.getvalue()


def test_the_rule():
    assert show_bar(True) is True and show_bar(False) is False
    with pytest.raises(ValueError, match="progress must be True, False or None, got 'yes'"):
        show_bar("yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="got 1"):
        show_bar(1)  # type: ignore[arg-type]


@pytest.mark.parametrize("tty", [False, True])
def test_api_and_cli_decide_alike(monkeypatch, tty):
    monkeypatch.setattr(sys, "stderr", _Tty() if tty else io.StringIO())
    assert show_bar(None) is tty
    assert show_progress(argparse.Namespace(quiet=False, progress=False)) is tty
    assert show_progress(argparse.Namespace(quiet=False, progress=True)) is True
    assert show_progress(argparse.Namespace(quiet=True, progress=False)) is False


def test_monte_carlo_draws_no_bar_into_a_captured_stderr(monkeypatch):
    assert "%|" not in _mc_stderr(monkeypatch, io.StringIO())  # the default: not a terminal, no bar
    assert "%|" in _mc_stderr(monkeypatch, io.StringIO(), progress=True)  # asked
    assert "%|" in _mc_stderr(monkeypatch, _Tty())  # a terminal
    assert "%|" not in _mc_stderr(monkeypatch, _Tty(), progress=False)  # asked not to
    with pytest.raises(ValueError, match="progress must be True, False or None, got 'yes'"):
        mc.monte_carlo(Passive(), 4, progress="yes", **KW)  # type: ignore[arg-type]


def _stderr_of(code_or_args: list[str], terminal: bool) -> str:
    """stderr of a child python, on a pseudo-terminal or a pipe."""
    cmd = [sys.executable, *code_or_args]
    if not terminal:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120).stderr
    pty = pytest.importorskip("pty")
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a new pty is 0 wide: no bar
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    out = b""
    try:
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            out += chunk
    finally:
        os.close(master)
        p.wait(timeout=120)
    return out.decode(errors="replace")


API = ["-c", "from suspension import montecarlo as mc, Passive; mc.monte_carlo(Passive(), 4, t_end=0.05, chunk_size=2)"]
CLI = ["-m", "suspension", "montecarlo", "--n", "4", "--t-end", "0.05", "--chunk-size", "2"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="pseudo-terminals as on the build machine")
def test_api_and_cli_show_the_bar_on_a_terminal_only():
    """Real processes: the API's default and the CLI's default both follow stderr."""
    for argv in (API, CLI):
        assert "%|" in _stderr_of(argv, terminal=True), argv
        assert "%|" not in _stderr_of(argv, terminal=False), argv
