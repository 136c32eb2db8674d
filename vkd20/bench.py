"""Accuracy-versus-time study (filled in by the bench issue)."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true")


def run_bench(args: argparse.Namespace) -> int:
    raise NotImplementedError
