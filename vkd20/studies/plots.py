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


def grid(width: float, height: float, rows: int, cols: int, **gridspec):
    """(fig, axes as a rows x cols array, unsqueezed) on the Agg backend; gridspec: e.g. width_ratios."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(rows, cols, figsize=(width, height), dpi=100, squeeze=False, gridspec_kw=gridspec or None)


def save_figure(fig, path: Path) -> None:
    """Tight layout, the PNG written atomically, the figure closed (a diagram: no legend, no title)."""
    import matplotlib.pyplot as plt

    from vkd20.atomic import atomic_write_bytes

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def save(fig, ax, path: Path, title: str) -> None:
    """Title, legend, tight layout, then the PNG written atomically; the figure is closed."""
    import matplotlib.pyplot as plt

    from vkd20.atomic import atomic_write_bytes

    ax.set_title(title, fontsize=9)
    if ax.get_legend() is None:
        ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def label_points(ax, points: list[tuple[float, float]], labels: list[str], fontsize: float = 6.5) -> None:
    """Label each point where its text overlaps no label placed before it (greedy, in display space), so
    a dense cluster stays readable; a label that finds no free place is left out of the plot."""
    fig = ax.figure
    fig.canvas.draw()                                  # fixes the transforms of the log axes
    placed: list[tuple[float, float, float, float]] = []
    w_char, h_text = fontsize * 0.62, fontsize * 1.5
    offsets = [(6, 4), (6, -12), (-8, 10), (6, 16), (6, -24), (-8, -18), (6, 28), (6, -36)]
    right = ax.transAxes.transform((1.0, 0.0))[0]
    for (x, y), text in zip(points, labels, strict=True):
        px, py = ax.transData.transform((x, y))
        width = w_char * len(text)
        near_edge = px + 8 + width > right            # try the left side first near the right edge
        for dx, dy in sorted(offsets, key=lambda o: (o[0] > 0) if near_edge else 0):
            x0 = px + dx if dx > 0 else px + dx - width
            box = (x0, py + dy, x0 + width, py + dy + h_text)
            if all(box[2] < b[0] or box[0] > b[2] or box[3] < b[1] or box[1] > b[3] for b in placed):
                placed.append(box)
                ax.annotate(text, (x, y), xytext=(dx, dy), textcoords="offset points", fontsize=fontsize,
                            ha="left" if dx > 0 else "right",
                            arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "0.5"} if abs(dy) > 10 else None)
                break
