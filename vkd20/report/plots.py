"""matplotlib without a display: one place that makes a figure and writes it atomically as PNG."""

from __future__ import annotations

import io
from pathlib import Path


def figure(width: float, height: float):
    """(fig, ax) on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(width, height), dpi=100)


def save(fig, ax, path: Path, title: str) -> None:
    """Title, legend, tight layout, then the PNG written atomically; the figure is closed."""
    import matplotlib.pyplot as plt

    from vkd20.output import atomic_write_bytes

    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
