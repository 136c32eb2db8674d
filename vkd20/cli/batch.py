"""`vkd20 batch JOBS -o DIR`: a glob of models or a manifest, every job rendered once into DIR on every local
core (or a Dask cluster), resumable, with one report. Exit 0 when every job succeeded (or was up to date), 1
when some failed (listed), 2 for bad JOBS or flags, 130 on Ctrl-C (the report and finished outputs kept)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vkd20.batch.flags import add_job_flags, scene_from_args
from vkd20.batch.jobs import JOB_KEYS
from vkd20.errors import UserError

# the render flags a batch's jobs take from its command line: a manifest's (jobs.py) and the device's
_VALUE_FLAGS = (*JOB_KEYS, "device", "api")


def cmd_batch(args: argparse.Namespace) -> int:
    from vkd20.batch import Batch, load_jobs
    from vkd20.batch.execute import parse_job
    from vkd20.batch.report import summary_lines
    from vkd20.progress import Progress

    if args.scheduler and args.cluster:
        raise UserError("--scheduler and --cluster are two ways to get a Dask cluster: give one")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise UserError(f"--workers: expected 1 to 1024 processes, got {args.workers}")
    jobs = load_jobs(args.jobs, _flags(args))
    for job in jobs:                  # every job's flags and scene keys checked before the first render: exit 2
        try:
            scene_from_args(parse_job(job))
        except UserError as exc:
            raise UserError(f"{args.jobs}: {job.name}: {exc}") from None
    from vkd20.batch.store import Store, is_url

    out = args.output if is_url(args.output) else Path(args.output)
    if isinstance(out, Path) and out.exists() and not out.is_dir():
        raise UserError(f"-o {out}: not a folder")
    Store(out)                                         # (an output URL's fsspec, checked now)
    client = cluster = None
    if args.cluster:
        from vkd20.batch.cluster import local_cluster

        cluster, client = local_cluster(args.cluster, args.threads)
    elif args.scheduler:
        from vkd20.batch.cluster import connect

        client = connect(args.scheduler)
    batch = Batch(jobs, out, workers=args.workers, threads=args.threads, client=client, force=args.force,
                  validation=args.validate)
    progress = Progress("batch", len(jobs))
    failed = 0
    try:
        for record in batch:
            failed += record["status"] == "failed"
            progress.step(f"{record['job']} {record['status']}")
    except KeyboardInterrupt:
        progress.close()
        for line in summary_lines(batch.summary):
            print(line, file=sys.stderr)
        print("interrupted: the report and every finished output are kept; run again to do the rest",
              file=sys.stderr)
        return 130
    finally:
        progress.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    for line in summary_lines(batch.summary):
        print(line, file=sys.stderr)
    print(f"{str(out).rstrip('/')}/report.jsonl")
    return 1 if failed else 0


def _flags(args: argparse.Namespace) -> list[str]:
    """The render flags given to the batch, as each job's argv carries them."""
    argv: list[str] = []
    for name in _VALUE_FLAGS:
        value = getattr(args, name, None)
        default = {"fps": 24.0, "api": "vulkan"}.get(name)
        if value is not None and value != default:
            argv += [f"--{name}", str(value)]
    for item in args.set or []:
        argv += ["--set", item]
    if args.profile:
        argv.append("--profile")
    return argv


def add_parsers(sub) -> None:
    b = sub.add_parser("batch", help="render a folder of models (a glob) or a manifest of jobs, on every core or "
                                     "a Dask cluster: resumable, one report",
                       description="Render every job of JOBS into DIR: JOBS is a glob of models ('assets/**/*.glb', "
                                   "quoted) or a manifest (.toml with [[job]] tables, or .jsonl); the render flags "
                                   "below apply to every job. Outputs mirror the models' paths; DIR/report.jsonl "
                                   "and DIR/contact.png report every job. A re-run skips up-to-date outputs.")
    b.add_argument("jobs", metavar="JOBS", help="a glob of .glb/.gltf/.obj files, or a manifest (.toml, .jsonl)")
    b.add_argument("-o", "--output", required=True, metavar="DIR|URL",
                   help="the folder the outputs go to, or an fsspec URL (s3://..., file://...; extra [dask])")
    b.add_argument("--workers", type=int, default=None,
                   help="local worker processes, each with its own renderer (default: one per core)")
    b.add_argument("--threads", type=int, default=None,
                   help="llvmpipe threads per worker (LP_NUM_THREADS; default: the cores divided among the workers)")
    b.add_argument("--force", action="store_true", help="render every job, up to date or not")
    b.add_argument("--scheduler", metavar="tcp://HOST:8786", help="run the jobs on this Dask scheduler's workers "
                                                                  "(extra [dask])")
    b.add_argument("--cluster", metavar="local:N",
                   help="start a Dask LocalCluster of N worker processes (extra [dask])")
    add_job_flags(b)
    b.set_defaults(func=cmd_batch)
