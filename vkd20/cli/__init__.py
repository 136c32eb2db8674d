"""Command line: one module per sub-command (render, batch, export_mesh, info, assets, figures, bench), each
adding its parser; this module builds the parser and runs a command with the one-line error handling.
main(argv) returns the exit code.

Exit codes: 0 success, 1 render failure or validation message, 2 bad input. Errors are one line.
"""

from __future__ import annotations

import argparse
import os
import sys

from vkd20.cli import assets, batch, bench, export_mesh, figures, info, render
from vkd20.errors import GPUHang, RenderError, UserError


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Show defaults, except where the help already says one or there is none (None, False)."""

    def _get_help_string(self, action):
        if "(default" in (action.help or "") or action.default in (None, False):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # one line, exit 2 (argparse would print the whole usage)
        print(f"error: {self.prog}: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    from vkd20 import __version__

    p = _Parser(prog="vkd20", description="Headless Vulkan renderer of a mapped 20-sided die.")
    p.add_argument("--version", action="version", version=f"vkd20 {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    for command in (render, batch, export_mesh, info, assets, figures, bench):   # one module per command
        command.add_parsers(sub)
    return p


def _require_bench_extra() -> None:
    import importlib.util

    missing = [m for m in ("flip_evaluator", "matplotlib", "tqdm") if importlib.util.find_spec(m) is None]
    if missing:
        raise UserError(f"this command needs {', '.join(missing)}: pip install 'vkd20[bench]'")


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that `finally` blocks remove temporary files."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _one_line(exc: BaseException, limit: int = 400) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():   # signals belong to the main thread
        return _main(argv)
    if hasattr(signal, "SIGXFSZ"):     # beyond `ulimit -f`, fail the write (EFBIG) instead of dying
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    previous_term = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous_term)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:      # argparse already printed its one-line usage error
        return 0 if exc.code == 0 else 2
    try:
        if getattr(args, "needs_bench", False):
            _require_bench_extra()
        return args.func(args)
    except UserError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except GPUHang as exc:
        # The runaway work would hold up a normal exit until it drains (minutes): leave now.
        print(f"error: {_one_line(exc)}", file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(exc.exit_code)
    except RenderError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("terminated", file=sys.stderr)
        return 143
    except RecursionError:
        print("error: input nested too deeply", file=sys.stderr)
        return 2
    except BrokenPipeError:          # `vkd20 info --keys | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except PermissionError as exc:     # a path under a folder the user may not enter, met where no check was
        print(f"error: cannot access {exc.filename or exc}: {exc.strerror or 'Permission denied'}", file=sys.stderr)
        return 1
    except MemoryError:
        print("error: out of memory (try a smaller --size or --samples 1)", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - the promise is one line, never a traceback
        if os.environ.get("VKD20_TRACEBACK"):
            raise
        print(f"error: internal failure: {type(exc).__name__}: {_one_line(exc, 200)} "
              "(set VKD20_TRACEBACK=1 for details)",
              file=sys.stderr)
        return 1


def entry() -> None:
    sys.exit(main())
