"""`vkd20 figures` and `vkd20 tess-sheet`: the documentation figures and the tessellation contact sheet."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_tess_sheet(args: argparse.Namespace) -> int:
    from vkd20.report.tessellation import contact_sheet

    print(contact_sheet(Path(args.output), quick=args.quick))
    return 0


def cmd_figures(args: argparse.Namespace) -> int:
    from vkd20.report.figures import make_figures

    for p in make_figures(Path(args.output)):
        print(p)
    return 0


def add_parsers(sub) -> None:
    t = sub.add_parser("tess-sheet", help="contact sheet of inner x outer tessellation levels (needs [bench])")
    t.add_argument("-o", "--output", default="vkd20-figures/tess-sheet.png",
                   help="PNG to write (`make docs`: docs/img)")
    t.add_argument("--quick", action="store_true", help="two levels instead of four")
    t.set_defaults(func=cmd_tess_sheet, needs_bench=True)

    f = sub.add_parser("figures", help="render the documentation figures into a folder")
    f.add_argument("-o", "--output", default="vkd20-figures", help="folder to write into (`make docs`: docs/img)")
    f.set_defaults(func=cmd_figures)
