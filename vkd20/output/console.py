"""What the command line prints about a finished render besides its output: warnings and validation."""

from __future__ import annotations

import sys


def report(warnings, problems) -> bool:
    """Print each warning and each validation message (one line each, on stderr); True if any validation
    message came (the command then exits 1: validation is law)."""
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    for m in problems:
        print(f"validation {m.severity}: {m.text}", file=sys.stderr)
    return bool(problems)
