"""Batch rendering, a stage above the back ends: many jobs (a glob of models or a manifest, vkd20/batch/jobs.py),
each one `vkd20 render` (vkd20/batch/execute.py), on a local pool of worker processes that each keep one
Renderer (vkd20/batch/pool.py) or on a Dask cluster (vkd20/batch/cluster.py); resumable (a job whose
outputs carry its key is skipped), a failed job one record, and one report (vkd20/batch/report.py).

    import vkd20.batch
    for record in vkd20.batch.run(vkd20.batch.load_jobs("assets/**/*.glb", ["--size", "256x256"]), "thumbs"):
        print(record["job"], record["status"])
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

from vkd20.batch.jobs import Job, job_key, load_jobs
from vkd20.batch.store import Store

__all__ = ["Batch", "Job", "load_jobs", "run", "up_to_date"]


def up_to_date(job: Job, store: Store, key: str) -> bool:
    """The job's output is there and its sidecar holds this key (same job, same inputs, same vkd20)."""
    text = store.read_text(f"{job.output}.json")
    if text is None:
        text = store.read_text(f"{job.output}/animation.json")          # (a folder of frames)
    try:
        return text is not None and store.exists(job.output) and json.loads(text).get("batch", {}).get("key") == key
    except (ValueError, AttributeError):
        return False


class Batch:
    """The jobs into out_dir; iterate it for each job's record as it finishes (skipped ones first), then read
    `summary`. workers: local worker processes (default: one per core; threads: llvmpipe's per worker);
    client: a dask.distributed Client to run them on instead; force: re-render jobs whose outputs are up to
    date; report: write out_dir/report.jsonl and contact.png (also when interrupted); on_start(pool): called
    with the local pool once its workers run."""

    def __init__(self, jobs: list[Job], out_dir: str | Path, *, workers: int | None = None,
                 threads: int | None = None, client=None, force: bool = False, report: bool = True,
                 validation: bool = False, on_start=None):
        self.jobs, self.store = list(jobs), Store(out_dir)
        self.out_dir = out_dir if self.store.url else Path(out_dir)
        self.workers, self.threads, self.client, self.force = workers, threads, client, force
        self.report, self.validation, self.on_start = report, validation, on_start
        self.summary: dict | None = None

    def __iter__(self) -> Iterator[dict]:
        self.store.prepare()
        with self.store.staging() as local:          # the report and the contact sheet, uploaded at the end
            yield from self._run(local)

    def _run(self, local: Path) -> Iterator[dict]:
        from vkd20.batch.report import CONTACT, REPORT, Report, write_contact_sheet

        log = Report(local) if self.report else None
        interrupted = True
        pool = None
        try:
            todo = []
            for job in self.jobs:
                t0 = time.perf_counter()
                key = job_key(job)
                key_ms = (time.perf_counter() - t0) * 1e3
                if not self.force and up_to_date(job, self.store, key):
                    record = {"job": job.name, "model": job.model, "status": "skipped", "outputs": [job.output],
                              "warnings": [], "key_ms": round(key_ms, 3)}
                    if log:
                        log.add(record)
                    yield record
                else:
                    todo.append((job, key))
                    if pool is None and self.client is None:      # the workers start while the keys are made
                        pool = self._pool()
                        pool.start(len(self.jobs))
            for record in self._render(todo, pool):
                if log:
                    log.add(record)
                yield record
            interrupted = False
        finally:
            if pool is not None:
                pool.close(self.out_dir)
            if log:
                self.summary = log.summary(interrupted, total=len(self.jobs))
                log.close(self.summary)
                sheet = write_contact_sheet(local, log.records, [j.name for j in self.jobs], self.store)
                self.store.commit(local, [REPORT] + ([CONTACT] if sheet else []))

    def _pool(self):
        from vkd20.batch.pool import LocalPool

        pool = LocalPool(self.workers, self.threads, validation=self.validation)
        if self.on_start is not None:
            self.on_start(pool)
        return pool

    def _render(self, todo: list[tuple[Job, str]], pool) -> Iterator[dict]:
        if not todo:
            return
        if self.client is not None:
            from vkd20.batch.cluster import run_on_dask

            yield from run_on_dask(self.client, todo, self.out_dir)
            return
        yield from pool.run(todo, self.out_dir)


def run(jobs: list[Job], out_dir: str | Path, **options) -> Iterator[dict]:
    """Each job's record as it finishes: iter(Batch(jobs, out_dir, **options)) (see Batch)."""
    return iter(Batch(jobs, out_dir, **options))
