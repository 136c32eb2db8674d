"""One job on a renderer that outlives it: the job's flags parsed as `vkd20 render` parses them, its scene,
its image or animation written atomically under the batch's folder with the job's key in the sidecar, and
the job's record (status, error line, warnings, times, outputs). A job's failure is its record, never the
batch's end; a Vulkan failure also says that the renderer must be made again."""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import time
from pathlib import Path

from vkd20.batch.flags import add_job_flags, scene_from_args, scene_inputs
from vkd20.batch.jobs import Job
from vkd20.errors import RenderError, UserError


class _JobParser(argparse.ArgumentParser):
    def error(self, message: str):       # a job's bad flag is its record's one line
        raise UserError(f"{self.prog}: {message}")


def job_parser() -> argparse.ArgumentParser:
    p = _JobParser(prog="job", add_help=False)
    p.add_argument("model", nargs="?")
    add_job_flags(p)
    return p


def parse_job(job: Job) -> argparse.Namespace:
    """The job's flags as `render` reads them; batch-wide ones it cannot take are refused (exit 2)."""
    args = job_parser().parse_args(list(job.argv))
    if args.api != "vulkan":
        raise UserError(f"{job.name}: a batch renders with Vulkan (--api gl is for one `vkd20 render`)")
    if args.profile:
        raise UserError(f"{job.name}: --profile is for one `vkd20 render` (each record has the job's times)")
    return args


class _Lent:
    """A renderer lent to render_animation, which closes what it is given: this one stays open."""

    def __init__(self, renderer):
        self.renderer = renderer

    def __enter__(self):
        return self.renderer

    def __exit__(self, *exc) -> None:
        pass


def execute(job: Job, out_dir: str | Path, key: str, renderer) -> dict:
    """Render the job into out_dir (a folder or an fsspec URL); its record. record["broken"]: a Vulkan
    failure, so the worker makes a new renderer."""
    from vkd20.batch.store import Store

    t0 = time.perf_counter()
    record: dict = {"job": job.name, "model": job.model, "outputs": [], "warnings": []}
    out = Path(job.output)
    try:
        store = Store(out_dir)
        with store.staging() as stage:
            out = stage / job.output
            args = parse_job(job)
            args.output = str(out)
            out.parent.mkdir(parents=True, exist_ok=True)
            extra = {"batch": {"key": key, "job": job.name}}
            if job.animated:
                frames, warnings = _animation(args, renderer, extra)
            else:
                frames, warnings = _still(args, out, renderer, extra)
            store.commit(stage, [job.output] if out.is_dir() else [job.output, f"{job.output}.json"])
        record.update(status="done", frames=frames, warnings=warnings, outputs=[job.output])
    except UserError as exc:
        record.update(status="failed", error=_one_line(exc), exit_code=exc.exit_code)
    except RenderError as exc:
        record.update(status="failed", error=_one_line(exc), exit_code=exc.exit_code, broken=True)
    except MemoryError:
        record.update(status="failed", error="out of memory (try a smaller --size or --samples 1)", exit_code=1,
                      broken=True)
    except OSError as exc:
        record.update(status="failed", error=f"cannot write {out}: {exc.strerror or exc}", exit_code=1)
    except Exception as exc:  # noqa: BLE001 - a job's internal failure is its record, not the batch's end
        record.update(status="failed", error=f"internal failure: {type(exc).__name__}: {_one_line(exc, 200)}",
                      exit_code=1, broken=True)
    record["job_s"] = time.perf_counter() - t0
    return record


def _still(args: argparse.Namespace, out: Path, renderer, extra: dict) -> tuple[int, list[str]]:
    from vkd20.output.images import output_kind, refuse_inputs_as_output, write_render

    kind = output_kind(out)
    scene = scene_from_args(args)
    refuse_inputs_as_output(out, scene_inputs(scene))
    result = renderer.render(scene, precision="8bit" if kind == "png" else "float")
    sidecar = result.sidecar
    sidecar.update(extra)
    problems = getattr(renderer, "validation_messages", [])
    if problems:
        raise RenderError(f"validation: {problems[0].text}")
    write_render(out, result)
    return 1, list(sidecar.get("warnings", []))


def _animation(args: argparse.Namespace, renderer, extra: dict) -> tuple[int, list[str]]:
    """render_animation as the CLI runs it, its console lines kept: the warnings are the record's."""
    import json

    from vkd20.output.images import refuse_inputs_as_output
    from vkd20.output.recording import render_animation

    scene = scene_from_args(args)
    refuse_inputs_as_output(Path(args.output), scene_inputs(scene))
    quiet = io.StringIO()
    with contextlib.redirect_stderr(quiet), contextlib.redirect_stdout(io.StringIO()):
        code = render_animation(args, scene, lambda: _Lent(renderer), extra)
    lines = quiet.getvalue().splitlines()
    if code != 0:
        raise RenderError(next((line for line in lines if line.startswith("validation")), "the animation failed"))
    side = json.loads(Path(f"{args.output}.json").read_text())
    return int(side["animation"]["frames"]), [line[len("warning: "):] for line in lines if line.startswith("warning: ")]


def _one_line(exc: BaseException, limit: int = 400) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def memory_fields(renderer) -> dict:
    """A record's memory: the worker's resident MB now and the MB its renderer's bounded caches hold (textures,
    vertex buffers, targets, CPU meshes; Renderer.memory), so that growth can be told from what the caches keep."""
    held = sum(renderer.memory().values()) / 2**20 if renderer is not None else 0.0
    return {"rss_mb": round(resident_mb(), 1), "held_mb": round(held, 1)}


def resident_mb() -> float:
    """This process's resident memory now (MB), from /proc (0 where there is none)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def quiet_stderr() -> None:
    """A worker's own stderr to /dev/null: what a job says is its record (the parent's console stays the
    progress bar and the summary)."""
    sys.stderr.flush()
    os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
