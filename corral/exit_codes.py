"""The exit codes of every ``corral`` command, in one place (what each means, in full:
:mod:`corral.commands.cli`'s docstring and docs/commands.md)."""

from __future__ import annotations

EXIT_OK = 0
EXIT_FAILURE = 1  # a failure while running: a process failed, an edit was refused, a session did not open
EXIT_BAD_INPUT = 2  # a flag, value or scenario that is not valid: one line naming it
EXIT_FLIGHT_FAILED = 3  # a flip, a violation or a ground contact (1, a process that failed, comes first)
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
