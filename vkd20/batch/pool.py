"""The local pool: N worker processes (vkd20/batch/worker.py), each with its own Renderer, fed one job at a
time. A worker that dies mid-job (a driver crash, the OOM killer, a kill) is replaced, the temporaries its
job left are removed and the job is tried once more on another worker, then recorded as failed; a stop
(Ctrl-C) ends every worker and removes their temporaries, so that nothing partial is left.

The cores: W workers each run Python and llvmpipe's rasterizer threads; `threads_per_worker` divides the
machine's cores between them (measured in `bench --study batch`: docs/batch.md).
"""

from __future__ import annotations

import collections
import multiprocessing
import multiprocessing.connection
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from vkd20.batch.jobs import Job

MAX_ATTEMPTS = 2          # a job whose worker died is tried once more elsewhere
MAX_START_FAILURES = 3    # workers that die before their first job, in all, before the batch gives up
DEPTH = 2                 # jobs sent to a worker ahead: the next one waits in its pipe while this one renders


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def threads_per_worker(workers: int) -> int:
    """llvmpipe's threads per worker: the cores divided among the workers (at least 1)."""
    return max(1, usable_cores() // max(1, workers))


class JobQueue:
    """The pending jobs grouped by model, so that a worker keeps to one model while it has jobs (its mesh,
    textures and pipelines are in that worker's caches: ten views of a model cost one parse, one upload and
    one set of pipelines, not one in each worker), and an idle worker takes a model no one else is on."""

    def __init__(self, items=()):
        self._groups: collections.OrderedDict[str, collections.deque] = collections.OrderedDict()
        self._count = 0
        for item in items:
            self.push(item)

    def __len__(self) -> int:
        return self._count

    def push(self, item, front: bool = False) -> None:
        group = self._groups.setdefault(item[0].model or "", collections.deque())
        group.appendleft(item) if front else group.append(item)
        self._count += 1

    def take(self, model: str | None, busy: set) -> tuple:
        """The next job for a worker last on `model`: of that model if any is left, else of a model no busy
        worker is on, else the first."""
        name = model if model in self._groups else next((g for g in self._groups if g not in busy),
                                                        next(iter(self._groups)))
        group = self._groups[name]
        item = group.popleft()
        if not group:
            del self._groups[name]
        self._count -= 1
        return item


@dataclass
class _Worker:
    process: multiprocessing.Process
    conn: multiprocessing.connection.Connection
    jobs: collections.deque = field(default_factory=collections.deque)   # (job, key, attempt, sent_at) sent
    ready: bool = False               # its Renderer made (the start-up is not a job's time)
    model: str | None = None          # the model of its last job (JobQueue)


class LocalPool:
    def __init__(self, workers: int | None = None, threads: int | None = None, *, validation: bool = False,
                 device: str | None = None):
        self.workers = max(1, workers or usable_cores())
        self.threads = threads or threads_per_worker(self.workers)
        self.validation, self.device = validation, device
        self._ctx = multiprocessing.get_context("spawn")     # a fresh interpreter: no parent's threads or driver
        self._live: list[_Worker] = []
        self.replaced = 0
        self.start_failures = 0

    def _start(self) -> _Worker:
        from vkd20.batch.worker import serve

        parent, child = self._ctx.Pipe()
        p = self._ctx.Process(target=serve, args=(child, self.threads, self.validation, self.device),
                              name="vkd20-batch-worker", daemon=True)
        p.start()
        child.close()
        w = _Worker(p, parent)
        self._live.append(w)
        return w

    def start(self, jobs: int) -> None:
        """Start the workers for `jobs` jobs (at most one each), without waiting for them to be ready."""
        while len(self._live) < min(self.workers, jobs):
            self._start()

    def run(self, jobs: list[tuple[Job, str]], out_dir: Path) -> Iterator[dict]:
        """Records as jobs finish: (job, key) pairs in, each job's record out once (done or failed)."""
        pending = JobQueue((job, key, 1) for job, key in jobs)
        try:
            self.start(len(pending))
            while pending or any(w.jobs for w in self._live):
                self._dispatch(pending, out_dir)
                waiting = [w for w in self._live if w.jobs or not w.ready]
                ready = multiprocessing.connection.wait([w.conn for w in waiting]
                                                        + [w.process.sentinel for w in waiting])
                for w in waiting:
                    if not w.ready:
                        self._starting(w, ready, pending)
                        continue
                    record = _receive(w, ready)
                    if record is not None:
                        job, key, attempt, sent = w.jobs.popleft()
                        record.update(attempts=attempt, round_trip_s=time.perf_counter() - sent)
                        self._dispatch(pending, out_dir)          # its next job before the parent's bookkeeping
                        yield record
                    elif w.jobs and (w.process.sentinel in ready or not w.process.is_alive()):
                        yield from self._died(w, pending, out_dir)
        finally:
            self.close(out_dir)

    def _dispatch(self, pending: JobQueue, out_dir: Path) -> None:
        """Fill every ready worker up to DEPTH jobs, keeping each to its model (JobQueue)."""
        for w in self._live:
            while w.ready and len(w.jobs) < DEPTH and pending:
                busy = {o.model for o in self._live if o.jobs and o is not w}
                job, key, attempt = pending.take(w.model, busy)
                w.model = job.model or ""
                w.jobs.append((job, key, attempt, time.perf_counter()))
                try:
                    w.conn.send((job, str(out_dir), key))
                except (BrokenPipeError, OSError):
                    break                                 # its death is seen by the wait

    def _starting(self, w: _Worker, ready: list, pending: JobQueue) -> None:
        """A worker's first word: "ready", or the error that keeps every worker from rendering (the batch's
        error, raised), or its death before either (replaced, up to MAX_START_FAILURES times in all)."""
        from vkd20.errors import RenderError, UserError

        message = _receive(w, ready)
        if message == "ready":
            w.ready = True
            return
        if isinstance(message, tuple) and message[0] == "error":
            _, code, line = message
            raise (UserError if code == 2 else RenderError)(f"batch worker: {line}")
        if message is None and (w.process.sentinel in ready or not w.process.is_alive()):
            w.process.join(timeout=5)
            self._live.remove(w)
            w.conn.close()
            self.start_failures += 1
            if self.start_failures >= MAX_START_FAILURES:
                raise RenderError(f"batch workers die before their first job (exit {w.process.exitcode}); "
                                  "try `vkd20 render` alone to see why")
            if pending:
                self._start()

    def _died(self, w: _Worker, pending: JobQueue, out_dir: Path) -> Iterator[dict]:
        """A worker that ended mid-job: its temporaries removed, its job tried again or recorded (and the
        job sent ahead to it, which it had not begun, queued again as it was)."""
        w.process.join(timeout=5)
        job, key, attempt, sent = w.jobs.popleft()
        for ahead, ahead_key, ahead_attempt, _ in reversed(w.jobs):
            pending.push((ahead, ahead_key, ahead_attempt), front=True)
        w.jobs.clear()
        remove_temporaries(out_dir, job.output, w.process.pid)
        self._live.remove(w)
        w.conn.close()
        code = w.process.exitcode
        how = f"signal {-code}" if code is not None and code < 0 else f"exit {code}"
        if attempt < MAX_ATTEMPTS:
            pending.push((job, key, attempt + 1), front=True)
        else:
            yield {"job": job.name, "model": job.model, "status": "failed", "outputs": [], "warnings": [],
                   "error": f"its worker died ({how}) on each of {attempt} attempts", "exit_code": 1,
                   "attempts": attempt, "worker": w.process.pid}
        self.replaced += 1
        if pending:
            self._start()

    def close(self, out_dir: Path | None = None) -> None:
        """Every worker ended (asked, then terminated), and what a job in flight left removed."""
        for w in self._live:
            if not w.jobs:
                try:
                    w.conn.send(None)
                except (BrokenPipeError, OSError):
                    pass
            else:
                w.process.terminate()            # SIGTERM: the job's finally blocks remove its temporaries
        for w in self._live:
            w.process.join(timeout=10)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(timeout=5)
            if out_dir is not None:
                for job, *_ in w.jobs:
                    remove_temporaries(out_dir, job.output, w.process.pid)
            w.jobs.clear()
            w.conn.close()
        self._live.clear()


def _receive(w: _Worker, ready: list):
    """What the worker sent, if its pipe is among the ready ones; None if not, or if it closed (its death)."""
    if w.conn not in ready:
        return None
    try:
        return w.conn.recv()
    except (EOFError, OSError):
        return None


def remove_temporaries(out_dir, name: str, pid: int | None) -> None:
    """What a job's writer left beside its output when its process was killed: the hidden `.NAME.tmpPID` and
    `.NAME.oldPID` names of vkd20/atomic.py (an image, its sidecar, an animation's files). (For an output
    URL the job wrote into a local temporary folder and uploads only whole files.)"""
    import shutil

    from vkd20.batch.store import is_url

    if pid is None or is_url(out_dir):
        return
    output = Path(out_dir) / name
    if not output.parent.is_dir():
        return
    for pattern in (f".{output.name}*.tmp{pid}", f".{output.name}*.old{pid}"):
        for p in output.parent.glob(pattern):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)       # (a folder of frames being written)
            else:
                p.unlink(missing_ok=True)
