"""Progress of long work (bench, figures, assets): a tqdm bar on a terminal, one line per step otherwise.

Lines go to stderr, so stdout stays the list of written files that scripts read.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def peak_rss_mb() -> float:
    """This process's peak resident memory (MB). VmHWM of its own address space: getrusage's ru_maxrss
    also counts the parent's memory at fork (Linux keeps it across exec), which makes a small child of a
    big process (a benchmark's) look big."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024     # KiB on Linux


class Progress:
    def __init__(self, desc: str, total: int | None = None):
        self.desc, self.total, self.done = desc, total, 0
        self._bar = None
        if sys.stderr.isatty():
            try:
                from tqdm import tqdm
            except ImportError:      # the [bench] extra is optional: fall back to lines
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(total=total, desc=desc, leave=False, file=sys.stderr)

    def step(self, label: str = "") -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.set_postfix_str(label, refresh=False)
            self._bar.update(1)
        else:
            of = f"/{self.total}" if self.total is not None else ""
            print(f"{self.desc} [{self.done}{of}] {label}".rstrip(), file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def iterate(items: Iterable[T], desc: str, total: int | None = None, label=str) -> Iterator[T]:
    """Yield items, reporting one step after each."""
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    with Progress(desc, total) as p:
        for item in items:
            yield item
            p.step(label(item))
