"""The exit statuses of every subcommand, one scheme (docs/reliability.md, "Exit codes").

A script can tell a result that failed its own checks (3) from bad input (2) and from an
error of the program or of its environment (1) without reading the output.
"""

from __future__ import annotations

__all__ = ["OK", "INTERNAL", "USAGE", "FAILED", "INTERRUPTED", "EPILOG"]

#: The run finished and its result passed its own checks.
OK = 0
#: An internal error: a bug, a numerical solver that failed, a full disk, out of memory.
INTERNAL = 1
#: Bad input: an unknown option, a value out of range, a path that cannot be written, a refused file.
USAGE = 2
#: The run finished and its result failed its own checks: a diverged run (simulate), runs that
#: diverged or exceeded a limit of the summary (montecarlo), a trade-off member without a design
#: or with failed nonlinear checks (tradeoff, reproduce), a design with no certificate or that
#: failed its verification (design, reproduce).
FAILED = 3
#: Interrupted by Ctrl-C (what was finished is kept; montecarlo prints the --resume line).
INTERRUPTED = 130

#: The exit statuses, as the epilog of ``--help``.
EPILOG = (
    "exit status: 0 the result passed its checks; "
    "2 bad input (an option, a config value, an output path, a refused file); "
    "3 the result failed its own checks (simulate: the run diverged; montecarlo: some runs diverged "
    "or exceeded a limit; "
    "tradeoff and reproduce: a member has no design or failed its nonlinear checks; design: no "
    "certificate or a failed verification); "
    "1 an internal error (a bug, a failed solver, a full disk); 130 interrupted (Ctrl-C)."
)
