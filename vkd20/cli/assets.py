"""`vkd20 assets`: the procedural textures regenerated deterministically, or checked (--check)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vkd20.errors import UserError


def cmd_assets(args: argparse.Namespace) -> int:
    from vkd20.assets.generate import check_all, write_all
    from vkd20.resources import DATA_DIR, INSTALLED

    if args.check:
        problems = check_all()
        for p in problems:
            print(f"differs: {p}", file=sys.stderr)
        if problems:
            print(f"error: {DATA_DIR} does not match the generators; run `python -m vkd20 assets`", file=sys.stderr)
            return 1
        print(f"{DATA_DIR} matches the generators")
        return 0
    if args.output is None and INSTALLED:
        raise UserError("assets: name a folder to write into with -o (the installed package's data is read-only)")
    out = Path(args.output) if args.output is not None else DATA_DIR
    if out.exists() and not out.is_dir():
        raise UserError(f"assets: -o {out} is not a folder")
    for path in write_all(out):
        print(path)
    return 0


def add_parsers(sub) -> None:
    a = sub.add_parser("assets", help="regenerate the procedural textures deterministically (--check: verify them)")
    a.add_argument("--check", action="store_true", help="compare the shipped data with a fresh generation")
    a.add_argument("-o", "--output", default=None,
                   help="folder to write into (default: the checkout's data/; required for an installed vkd20)")
    a.set_defaults(func=cmd_assets)
