"""A local batch worker: a process that keeps one Renderer (one device, warm pipelines, bounded caches) for all
the jobs its pool sends it, one at a time over a pipe, and answers each with its record.

llvmpipe's own threads (LP_NUM_THREADS) are set before the driver loads, so that the pool's workers and
their rasterizer threads divide the cores between them (vkd20/batch/pool.py chooses). SIGINT is the parent's
to handle (it stops the batch); SIGTERM ends the worker with its temporaries removed.
"""

from __future__ import annotations

import os
import signal
import time


class Terminated(BaseException):
    """SIGTERM in a worker: raised in its main thread, so that the job's `finally` blocks clean up."""


def _terminated(signum, frame):
    raise Terminated()


def serve(conn, threads: int, validation: bool = False, device: str | None = None, quiet: bool = True) -> None:
    """The worker process's main: make the Renderer and say "ready" (or the error that stops it, as
    ("error", exit code, line)), then receive (job, out_dir, key) until None and send each job's record."""
    os.environ["LP_NUM_THREADS"] = str(threads)          # before the Vulkan driver is loaded
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _terminated)
    from vkd20.batch.execute import execute, memory_fields, quiet_stderr
    from vkd20.errors import RenderError, UserError
    from vkd20.renderer import Renderer

    if quiet:
        quiet_stderr()
    renderer = None
    try:
        try:
            renderer = Renderer(validation=validation, device=device)
        except (UserError, RenderError) as exc:               # no Vulkan device, no driver: the batch's error
            conn.send(("error", exc.exit_code, " ".join(str(exc).split())))
            return
        conn.send("ready")
        first = True
        while True:
            t0 = time.perf_counter()
            try:
                message = conn.recv()
            except EOFError:                             # the parent went away
                return
            waited = time.perf_counter() - t0            # (its first: the batch's start, not a job's)
            if message is None:
                return
            job, out_dir, key = message
            if renderer is None:
                renderer = Renderer(validation=validation, device=device)
            record = execute(job, out_dir, key, renderer)
            if record.pop("broken", False):              # a Vulkan failure: a fresh device for the next job
                renderer.close()
                renderer = None
            record.update(worker=os.getpid(), **memory_fields(renderer), **({} if first else {"wait_s": waited}))
            first = False
            conn.send(record)
    except (Terminated, KeyboardInterrupt):
        return
    finally:
        if renderer is not None:
            renderer.close()
