"""The two kinds of failure the CLI reports, each as one line with its own exit code."""


class UserError(Exception):
    """Bad input (scene, file, option, missing SPIR-V, missing driver): exit code 2."""

    exit_code = 2


class RenderError(Exception):
    """The device failed or validation spoke: exit code 1."""

    exit_code = 1


class GPUHang(RenderError):
    """The fence did not signal in time. The device is abandoned: waiting for it would block until the
    runaway work drains (minutes), and destroying objects it still uses is undefined."""


def show(value, limit: int = 60) -> str:
    """repr(value), cut to a readable length: an error must stay one short line whatever the input."""
    r = repr(value)
    return r if len(r) <= limit else f"{r[:limit - 15]}... ({len(r)} chars)"
