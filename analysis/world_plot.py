"""Top-down drawing of a world: walls, location points, event lines, targets, obstacles."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from rcnav.mjcf.spec import WorldSpec  # noqa: E402
from rcnav.mjcf.world import wall_boxes  # noqa: E402

WALL_COLOUR = "#3259d9"
TARGET_COLOUR = "#f2d91a"
OBSTACLE_COLOUR = "#d94033"


def draw_world(spec: WorldSpec, ax=None, labels: bool = True, alpha: float = 1.0):
    """Draws the world on ``ax`` (a new figure if None) and returns the axes."""
    if ax is None:
        width, height = spec.size
        _, ax = plt.subplots(figsize=(7, 7 * height / width))
    for x, y, hx, hy in wall_boxes(spec):
        ax.add_patch(Rectangle((x - hx, y - hy), 2 * hx, 2 * hy, color=WALL_COLOUR, alpha=alpha, lw=0))
    h = spec.targets.half_size
    for x, y in spec.target_points:
        ax.add_patch(Rectangle((x - h, y - h), 2 * h, 2 * h, color=TARGET_COLOUR, ec="k", lw=0.5))
    for o in spec.obstacles:
        hx, hy = o.half_size
        ax.add_patch(Rectangle((o.p0[0] - hx, o.p0[1] - hy), 2 * hx, 2 * hy, color=OBSTACLE_COLOUR,
                               alpha=0.8, lw=0))
        if o.kind == "patrol":
            ax.plot([o.p0[0], o.p1[0]], [o.p0[1], o.p1[1]], color=OBSTACLE_COLOUR, lw=1, ls=":")
    if labels:
        for i, (x, y) in enumerate(spec.location_points):
            ax.plot(x, y, marker="^", color="#2a8a2a", ms=4)
            ax.annotate(str(i), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=6)
        for e in spec.events:
            ax.plot([e.p0[0], e.p1[0]], [e.p0[1], e.p1[1]], color="#b01ab0", lw=2)
            mx, my = (e.p0[0] + e.p1[0]) / 2, (e.p0[1] + e.p1[1]) / 2
            dx, dy = e.direction
            ax.annotate("", xy=(mx + 0.25 * dx, my + 0.25 * dy), xytext=(mx, my),
                        arrowprops=dict(arrowstyle="->", color="#b01ab0"))
            ax.annotate(f"E{e.id}", (mx + 0.3 * dx, my + 0.3 * dy), fontsize=8, color="#b01ab0")
        x, y = spec.start_point
        ax.plot(x, y, marker="o", color="k", ms=5)
    ax.set_xlim(0, spec.size[0])
    ax.set_ylim(0, spec.size[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{spec.name}" + (f" ({spec.paper})" if spec.paper else ""), fontsize=9)
    return ax


def save_world_png(spec: WorldSpec, path: str, dpi: int = 120) -> None:
    ax = draw_world(spec)
    ax.figure.tight_layout()
    ax.figure.savefig(path, dpi=dpi)
    plt.close(ax.figure)
