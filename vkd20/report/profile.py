"""`bench --study profile`: where a whole `python -m vkd20 render` process spends its time (the phases of
`render --profile`), medians of runs after one untimed run that fills Mesa's shader disk cache."""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

COLUMNS = ["phase", "ms_median", "ms_min", "runs"]


def profile_study(runs: int = 3, scene: str = "full") -> list[dict]:
    phases: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "vkd20", "render", "--scene", scene, "--profile", "-o", str(Path(d) / "x.png")]
        for k in range(runs + 1):
            p = subprocess.run(cmd, check=True, capture_output=True, text=True)
            if not k:
                continue
            for line in p.stderr.splitlines()[1:]:          # after the header: "phase ... ms"
                name, _, ms = line.rpartition(" ")
                phases.setdefault(name.strip(), []).append(float(ms))
    return [{"phase": name, "ms_median": statistics.median(v), "ms_min": min(v), "runs": len(v)}
            for name, v in phases.items()]
