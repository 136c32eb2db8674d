"""The batch on a Dask cluster (the `dask` extra: `pip install 'vkd20[dask]'`): a model's jobs one Dask task (up
to CHUNK, so that its views share one worker's mesh, textures and pipelines), each Dask worker process keeping
one Renderer for all the tasks it runs (a worker plugin closes it when the worker ends). `--cluster local:N`
starts a LocalCluster of N single-threaded worker processes on this machine; `--scheduler tcp://HOST:8786`
sends the jobs to a running one (its workers need vkd20 and its inputs at the same paths, and the output
folder shared). A task whose worker dies is retried once elsewhere (distributed.scheduler.allowed-failures =
1 for a LocalCluster; a running scheduler keeps its own setting), then recorded as failed."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

from vkd20.batch.jobs import Job
from vkd20.errors import UserError

PLUGIN = "vkd20-renderer"
_RENDERER: list = []          # this worker process's Renderer (made by its first task)


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise UserError("a Dask cluster needs the dask extra: pip install 'vkd20[dask]'") from None
    return distributed


def local_cluster(spec: str, threads: int | None = None):
    """--cluster local:N: a LocalCluster of N worker processes, one thread each, llvmpipe's threads divided."""
    from vkd20.batch.pool import threads_per_worker

    try:
        kind, n = spec.split(":")
        workers = int(n)
        assert kind == "local" and 1 <= workers <= 1024
    except (ValueError, AssertionError):
        raise UserError(f"--cluster: expected local:N (N worker processes), got {spec!r}") from None
    distributed = _import_distributed()
    import dask

    dask.config.set({"distributed.scheduler.allowed-failures": 1})
    lp = str(threads or threads_per_worker(workers))
    os.environ["LP_NUM_THREADS"] = lp                    # (the workers inherit it before their driver loads)
    cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    return cluster, distributed.Client(cluster)


def connect(address: str):
    distributed = _import_distributed()
    try:
        return distributed.Client(address, timeout="20s")
    except OSError as exc:
        raise UserError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc})") from None


def close_renderer() -> None:
    while _RENDERER:
        _RENDERER.pop().close()


def renderer_plugin():
    """A WorkerPlugin that closes the worker's Renderer when the worker ends (Vulkan objects are closed,
    never left to the process's exit). Made here: distributed is an extra."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class RendererPlugin(WorkerPlugin):
        name = PLUGIN

        def teardown(self, worker) -> None:
            import vkd20.batch.cluster as cluster  # (the module's own list, not a pickled copy)

            cluster.close_renderer()

    return RendererPlugin()


def render_task(jobs: list[tuple[Job, str]], out_dir: str) -> list[dict]:
    """A model's jobs (up to CHUNK) on this Dask worker's Renderer (made on its first task, kept for the next
    ones), in turn: one task per model's views keeps its mesh, textures and pipelines in one worker."""
    from vkd20.batch.execute import execute, memory_fields
    from vkd20.renderer import Renderer

    records = []
    for job, key in jobs:
        if not _RENDERER:
            _RENDERER.append(Renderer())
        record = execute(job, out_dir, key, _RENDERER[0])
        if record.pop("broken", False):
            _RENDERER.pop().close()
        record.update(worker=os.getpid(), **memory_fields(_RENDERER[0] if _RENDERER else None))
        records.append(record)
    return records


CHUNK = 10        # jobs of one model per Dask task (its records come together)


def chunks(todo: list[tuple[Job, str]]) -> list[list[tuple[Job, str]]]:
    """The jobs grouped by model, in order of first appearance, each group cut into tasks of CHUNK."""
    groups: dict[str, list] = {}
    for job, key in todo:
        groups.setdefault(job.model or "", []).append((job, key))
    return [g[i:i + CHUNK] for g in groups.values() for i in range(0, len(g), CHUNK)]


def run_on_dask(client, todo: list[tuple[Job, str]], out_dir: Path) -> Iterator[dict]:
    distributed = _import_distributed()
    client.register_plugin(renderer_plugin(), name=PLUGIN)
    from vkd20.batch.store import is_url

    target = str(out_dir) if is_url(out_dir) else str(Path(out_dir).resolve())
    futures = {client.submit(render_task, chunk, target, pure=False, key=f"vkd20-{i}-{chunk[0][1][:12]}"): chunk
               for i, chunk in enumerate(chunks(todo))}
    try:
        for future in distributed.as_completed(futures):
            try:
                records = future.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker (died twice) and the like: the jobs' records
                error = f"its Dask task failed: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
                records = [{"job": job.name, "model": job.model, "status": "failed", "outputs": [], "warnings": [],
                            "error": error, "exit_code": 1} for job, _ in futures[future]]
            yield from records
    finally:
        client.cancel(list(futures))
