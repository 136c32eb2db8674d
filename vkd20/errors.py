"""The two kinds of failure the CLI reports, each as one line with its own exit code."""


class UserError(Exception):
    """Bad input (scene, file, option, missing SPIR-V, missing driver): exit code 2."""

    exit_code = 2


class RenderError(Exception):
    """The device failed or validation spoke: exit code 1."""

    exit_code = 1
