"""Localising what the learned detector flags: per-token attributions aggregated per step and per
robot (beyond the paper: its §V names the missing localisation).

The attribution of a token is gradient x input on the token's features (the input of the
linear projection): the magnitude of the token's first-order share in the *spurious* logit,
``|sum_f x_f * d logit / d x_f|``. It was chosen over attention rollout because the detector's
decision goes through max pooling and an MLP head that rollout ignores, while gradient x input
follows the whole network, costs one backward pass per batch and is exact for the linear part.
The magnitude, not the sign, is kept: the features are embeddings and
signed codes measured from an arbitrary zero, so the sign of a share says little (on a planted
test task the signed score finds the planted step at chance, its magnitude 8 times in 10). The
blamed step (robot) is the one whose tokens weigh most in the logit. Tokens are in log order,
so token ``j`` of a trajectory is its ``j``-th action.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..data.trajlog import Trajectory
from .encoding import Vocabulary, encode
from .model import Detector

__all__ = ["Explanation", "explain", "token_attributions"]


def token_attributions(model: Detector, trajectories: Sequence[Trajectory], vocab: Vocabulary,
                       batch_size: int = 64) -> list[np.ndarray]:
    """Gradient x input per token (one array of length = number of actions per trajectory).

    >>> from nwnlib.data.trajlog import loads
    >>> from nwnlib.detect.detector_params import ModelConfig
    >>> t = loads("r1(5):p9(y4),p6(y3)\\nr1(9):p6(y3),p3(y1)-r2(5):p9(y4),p6(y3)\\n")
    >>> v = Vocabulary.fit(t)
    >>> [a.shape for a in token_attributions(Detector(ModelConfig(layers=1), v), t, v)]
    [(3,)]
    """
    model.eval()
    out: list[np.ndarray] = []
    captured: dict[str, torch.Tensor] = {}

    def leaf(_module, args):  # make the projection's input a leaf that keeps its gradient
        captured["x"] = args[0].detach().requires_grad_(True)
        return (captured["x"],)

    handle = model.proj.register_forward_pre_hook(leaf)
    try:
        for k in range(0, len(trajectories), batch_size):
            group = trajectories[k:k + batch_size]
            b = encode(group, vocab)
            logit = model(b)                                                       # (B,)
            logit.sum().backward()
            x = captured["x"]                                                       # (B, L, W)
            score = (x.grad * x).sum(-1).abs().detach().numpy()                     # (B, L)
            for i, t in enumerate(group):
                out.append(score[i, :sum(len(s) for s in t)].copy())
            model.zero_grad(set_to_none=True)
    finally:
        handle.remove()
    return out


@dataclass(frozen=True)
class Explanation:
    """Attribution summed per step (``steps[k]``) and per robot id (``robots[id]``), with the
    highest-blame step and robot."""

    steps: np.ndarray
    robots: dict[int, float]

    @property
    def step(self) -> int:
        return int(np.argmax(self.steps))

    @property
    def robot(self) -> int:
        return max(self.robots, key=lambda r: (self.robots[r], -r))

    def top_steps(self, k: int) -> list[int]:
        return [int(i) for i in np.argsort(-self.steps, kind="stable")[:k]]


def explain(model: Detector, trajectories: Sequence[Trajectory], vocab: Vocabulary
            ) -> list[Explanation]:
    """Per-step and per-robot attributions of each trajectory (see the module docstring)."""
    out = []
    for t, a in zip(trajectories, token_attributions(model, trajectories, vocab), strict=True):
        steps = np.zeros(len(t))
        robots: dict[int, float] = {}
        j = 0
        for k, step in enumerate(t):
            for action in step:
                steps[k] += a[j]
                robots[action.robot] = robots.get(action.robot, 0.0) + float(a[j])
                j += 1
        out.append(Explanation(steps, robots))
    return out
