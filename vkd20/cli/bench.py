"""`vkd20 bench`: the studies of vkd20/studies, what accuracy costs in time (options in vkd20/bench.py)."""

from __future__ import annotations

import argparse


def cmd_bench(args: argparse.Namespace) -> int:
    from vkd20.bench import run_bench

    return run_bench(args)


def add_parsers(sub) -> None:
    b = sub.add_parser("bench", help="accuracy-versus-time study of every quality knob (needs [bench])")
    from vkd20.bench import add_arguments

    add_arguments(b)
    b.set_defaults(func=cmd_bench, needs_bench=True)
