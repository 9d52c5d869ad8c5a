"""Figures of environments and logs for the notebooks (matplotlib; no logic lives in notebooks).

``plot_environment`` draws an environment's geometry (paper Fig. "ShoppingMall", §IV): walls,
the goal point of every place with its labels, and the move graph with nominal durations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import matplotlib.axes

    from .env import Environment

__all__ = ["plot_environment"]


def plot_environment(env: Environment, ax: matplotlib.axes.Axes | None = None,
                     durations: bool = True) -> matplotlib.axes.Axes:
    """Draw ``env`` (it needs geometry) onto ``ax`` (a new figure when None); return the axes.

    >>> import matplotlib; matplotlib.use("Agg")
    >>> from nwnlib.env import load
    >>> ax = plot_environment(load("shopping_mall"))
    >>> len(ax.patches)   # 24 wall boxes
    24
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    if env.geometry is None:
        raise ValueError(f"environment {env.name!r} ({env.source}) has no geometry to draw")
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 6))
    g = env.geometry
    for x0, y0, x1, y1 in g.walls:
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="0.25", lw=0))
    drawn: set[frozenset[str]] = set()
    for a, b, seconds in env.directed_moves():
        edge = frozenset((a, b))
        (xa, ya), (xb, yb) = env.goal(a), env.goal(b)
        back = env.moves.get((b, a))
        if edge in drawn:
            continue
        drawn.add(edge)
        ax.plot([xa, xb], [ya, yb], color="tab:blue", lw=1, alpha=0.5, zorder=1)
        if durations:
            text = f"{seconds:g}" if back in (None, seconds) else f"{seconds:g}/{back:g}"
            ax.text((xa + xb) / 2, (ya + yb) / 2, text, fontsize=7, color="tab:blue",
                    ha="center", va="center", zorder=3,
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8})
    starts = {r.start for r in env.robots}
    for p in env.places:
        x, y = env.goal(p)
        ax.scatter([x], [y], s=60, color="tab:red" if p in starts else "tab:orange", zorder=2)
        ax.annotate(f"{p} {{{','.join(sorted(env.labels(p)))}}}", (x, y), xytext=(4, 5),
                    textcoords="offset points", fontsize=8)
    x0, y0, x1, y1 = g.bounds
    ax.set_xlim(x0 - 0.05, x1 + 0.05)
    ax.set_ylim(y0 - 0.05, y1 + 0.05)
    ax.set_aspect("equal")
    ax.set_title(f"{env.name}: {len(env.places)} places, {len(env.moves)} directed moves, "
                 f"{env.n_robots} robots (start in red)", fontsize=9)
    return ax
