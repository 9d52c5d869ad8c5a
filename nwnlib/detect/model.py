"""The Transformer classifier of trajectories (paper §III-E, docs/design.md §7).

Tokens (``encoding.py``) go through a linear projection to ``d_model`` (256), a Transformer
encoder (``heads`` heads, GELU feed-forward of width ``ff``, ``layers`` layers, padding mask),
max pooling over the real tokens (mean as an ablation), and an MLP head of two linear layers
with GELU, giving one logit (the sigmoid of it is the probability of *spurious*; training uses
``BCEWithLogitsLoss`` on the logit). The robot and place embeddings are trained with the rest
(the authors' notebook detached them; the paper trains them).

The paper's ablations are configurations (:data:`CONFIGS`): ``onehot`` and ``raw`` encodings,
``mean_pool``, ``reduced_heads`` (fewer heads and layers), ``increased_heads`` (so many heads that
each has 2 dimensions).
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from . import encoding
from .detector_params import CONFIGS, ModelConfig
from .encoding import EMBED, Batch, Vocabulary, duration_angle, sinusoidal

__all__ = ["CONFIGS", "Detector", "ModelConfig", "token_width"]


def token_width(config: ModelConfig, vocab: Vocabulary) -> int:
    """The width of one action token under ``config.encoding`` (the projection's input):
    ``encoding.token_width`` of the vocabulary's labels, robots and places.

    >>> from nwnlib.data.trajlog import loads
    >>> vocab = Vocabulary.fit(loads("r1(5):p9(y4),p6(y3)\\nr1(9):p6(y3),p3(y1)\\n"))
    >>> [token_width(ModelConfig(encoding=e), vocab) for e in ("learned", "onehot", "raw")]
    [133, 47, 7]

    (3 labels: 96 + 3 + 2 + 32; one robot and three places, each with the unknown id: 2 + 2 * 4
    + 3 + 2 + 32.)
    """
    return encoding.token_width(vocab.n_labels, config.encoding, len(vocab.robots),
                                len(vocab.places))


class Detector(nn.Module):
    """The classifier; ``forward(batch)`` gives logits ``(B,)``.

    >>> from nwnlib.data.trajlog import loads
    >>> t = loads("r1(5):p9(y4),p6(y3)\\nr1(9):p6(y3),p3(y1)\\n")
    >>> vocab = Vocabulary.fit(t)
    >>> from nwnlib.detect.encoding import encode
    >>> Detector(ModelConfig(layers=1), vocab)(encode(t, vocab)).shape
    torch.Size([1])
    """

    def __init__(self, config: ModelConfig, vocab: Vocabulary):
        super().__init__()
        self.config, self.t_max = config, vocab.t_max
        self.n_robots, self.n_places = len(vocab.robots) + 1, len(vocab.places) + 1  # + unknown
        if config.encoding == "learned":
            self.robot_emb = nn.Embedding(self.n_robots, EMBED)
            self.place_emb = nn.Embedding(self.n_places, EMBED)   # shared by start and end
        self.width = width = token_width(config, vocab)
        self.proj = nn.Linear(width, config.d_model)
        layer = nn.TransformerEncoderLayer(config.d_model, config.heads, config.ff, config.dropout,
                                           activation="gelu", batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, config.layers, enable_nested_tensor=False)
        self.head = nn.Sequential(nn.Linear(config.d_model, config.head_hidden), nn.GELU(),
                                  nn.Linear(config.head_hidden, 1))

    def tokens(self, b: Batch) -> torch.Tensor:
        """The token of every action ``(B, L, width)``."""
        c = self.config
        if c.encoding == "raw":
            return torch.cat([b.robot_raw[..., None], b.place_raw, b.label_raw,
                              b.duration[..., None], b.step.float()[..., None]], dim=-1)  # (B, L, 7)
        if c.encoding == "learned":
            who = self.robot_emb(b.robot)                                         # (B, L, 32)
            where = torch.cat([self.place_emb(b.p_start), self.place_emb(b.p_end)], -1)  # (B, L, 64)
        else:
            who = nn.functional.one_hot(b.robot, self.n_robots).float()           # (B, L, R)
            where = torch.cat([nn.functional.one_hot(b.p_start, self.n_places),
                               nn.functional.one_hot(b.p_end, self.n_places)], -1).float()
        return torch.cat([who, where, b.labels, duration_angle(b.duration, self.t_max),
                          sinusoidal(b.step)], dim=-1)                             # (B, L, 140)

    def forward(self, b: Batch) -> torch.Tensor:
        x = self.proj(self.tokens(b))                                             # (B, L, 256)
        x = self.encoder(x, src_key_padding_mask=~b.mask)                        # (B, L, 256)
        m = b.mask[..., None]                                                     # (B, L, 1)
        if self.config.pool == "max":
            pooled = x.masked_fill(~m, float("-inf")).amax(dim=1)               # (B, 256)
        else:
            pooled = (x * m).sum(dim=1) / m.sum(dim=1).clamp_min(1)              # (B, 256)
        return self.head(pooled).squeeze(-1)                                      # (B,)

    def config_dict(self) -> dict:
        return dataclasses.asdict(self.config)
