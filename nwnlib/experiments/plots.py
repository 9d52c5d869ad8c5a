"""Figures of environments and logs for the notebooks (matplotlib; no logic lives in notebooks).

``plot_environment`` draws an environment's geometry (paper Fig. "ShoppingMall", §IV): walls,
the goal point of every place with its labels, and the move graph with nominal durations.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import matplotlib.axes

    from ..core.env import Environment

__all__ = ["plot_durations", "plot_environment", "plot_evaluation", "plot_lengths", "plot_paths"]


def plot_environment(env: Environment, ax: matplotlib.axes.Axes | None = None,
                     durations: bool = True) -> matplotlib.axes.Axes:
    """Draw ``env`` (it needs geometry) onto ``ax`` (a new figure when None); return the axes.

    >>> import matplotlib; matplotlib.use("Agg")
    >>> from nwnlib.core.env import load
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


def plot_paths(env: Environment, paths, ax: matplotlib.axes.Axes | None = None
               ) -> matplotlib.axes.Axes:
    """The map with planned paths (``{(a, b): (K, 2) points}``, e.g. ``Planner.plan_all()``)."""
    ax = plot_environment(env, ax, durations=False)
    for (a, b), pts in paths.items():
        if a < b:  # one direction per edge is enough to see the routes
            ax.plot(pts[:, 0], pts[:, 1], lw=1.2, color="tab:green", alpha=0.8, zorder=2)
    ax.set_title(f"{env.name}: RRT* paths of {len(paths)} directed moves", fontsize=9)
    return ax


def plot_durations(tables, ax: matplotlib.axes.Axes | None = None) -> matplotlib.axes.Axes:
    """Mean and std of every directed move per profile (``{"nominal": table, ...}``)."""
    import matplotlib.pyplot as plt
    import numpy as np

    if ax is None:
        _, ax = plt.subplots(figsize=(10, 3.5))
    ref = next(iter(tables.values()))
    moves = sorted(ref.moves)
    x = np.arange(len(moves))
    width = 0.8 / len(tables)
    for k, (name, table) in enumerate(tables.items()):
        mean = [table.get(*mv).mean for mv in moves]
        std = [table.get(*mv).std for mv in moves]
        ax.bar(x + (k - (len(tables) - 1) / 2) * width, mean, width, yerr=std, label=name,
               capsize=1.5, error_kw={"lw": 0.6})
    ax.set_xticks(x, [f"p{a}→p{b}" for a, b in moves], rotation=90, fontsize=7)
    ax.set_ylabel("seconds")
    ax.legend(fontsize=8)
    ax.set_title("VMAS move durations per profile (mean ± std over the samples)", fontsize=9)
    return ax


def plot_lengths(steps_by_label, ax: matplotlib.axes.Axes | None = None) -> matplotlib.axes.Axes:
    """Histogram of trajectory lengths (steps) per label (``{label: [steps, ...]}``)."""
    import matplotlib.pyplot as plt
    import numpy as np

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 3))
    top = max((max(v) for v in steps_by_label.values() if len(v)), default=1)
    bins = np.arange(0.5, top + 1.5, max(1, top // 40))
    for label, steps in steps_by_label.items():
        ax.hist(steps, bins=bins, alpha=0.6, label=str(label))
    ax.set_xlabel("steps")
    ax.set_ylabel("trajectories")
    ax.legend(fontsize=8)
    return ax


def plot_evaluation(result, axes=None):
    """Confusion matrix, ROC curve and training curves of a train-stage result (three axes)."""
    import matplotlib.pyplot as plt
    import numpy as np

    if axes is None:
        _, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    ax_c, ax_r, ax_t = axes
    m = result["model"]
    cm = np.array([[m["tn"], m["fp"]], [m["fn"], m["tp"]]])
    ax_c.imshow(cm, cmap="Blues")
    for (i, j), v in np.ndenumerate(cm):
        ax_c.text(j, i, str(v), ha="center", va="center",
                  color="white" if v > cm.max() / 2 else "black")
    ax_c.set_xticks([0, 1], ["normal", "spurious"])
    ax_c.set_yticks([0, 1], ["normal", "spurious"])
    ax_c.set_xlabel("predicted")
    ax_c.set_ylabel("true")
    ax_c.set_title(f"{result['case']}: test confusion (n={m['n']})", fontsize=9)
    y = np.asarray(result["test_scores"]["y"])
    p = np.asarray(result["test_scores"]["p"])
    order = np.argsort(-p, kind="mergesort")
    pos, neg = max(1, int(y.sum())), max(1, int((1 - y).sum()))
    tpr = np.concatenate([[0], np.cumsum(y[order]) / pos])
    fpr = np.concatenate([[0], np.cumsum(1 - y[order]) / neg])
    ax_r.plot(fpr, tpr, color="tab:blue")
    ax_r.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--")
    ax_r.set_xlabel("false positive rate")
    ax_r.set_ylabel("true positive rate")
    ax_r.set_title(f"ROC (AUC {m['roc_auc']:.3f})", fontsize=9)
    h = result["history"]
    ep = [r["epoch"] for r in h]
    ax_t.plot(ep, [r["train_loss"] for r in h], label="train loss")
    ax_t.plot(ep, [r["val_loss"] for r in h], label="validation loss")
    ax_t.plot(ep, [r["val_f1"] for r in h], label="validation F1")
    ax_t.axvline(result["best_epoch"], color="0.5", lw=0.8, ls=":")
    ax_t.set_xlabel("epoch")
    ax_t.legend(fontsize=7)
    ax_t.set_title(f"training (best epoch {result['best_epoch']})", fontsize=9)
    return axes
