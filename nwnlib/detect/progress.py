"""How far a fit is: one line per epoch, or a bar on a terminal (docs/design.md §9, issue 20).

``make reproduce`` runs each stage's notebook through papermill, which forwards what a cell
prints to the console (``--log-output``); a tqdm bar there would be a stream of carriage returns,
so where standard error is not a terminal (papermill, a notebook, a CI log) a fit prints one line
per epoch: the losses, the seconds per epoch and the most time left (early stopping on the
validation loss usually ends a fit sooner, so the remaining time is an upper bound). On a
terminal (``nwn train``) it is a tqdm bar as before.

``progress`` arguments across the package are ``False`` (silent), ``True`` (labelled "fit") or a
string naming the fit in the lines (``"train forbidden_zone"``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["EpochLines", "NoProgress", "epochs", "duration"]


def duration(seconds: float) -> str:
    """``seconds`` for a person: ``"42 s"``, ``"3.5 min"``, ``"1 h 05 min"``.

    >>> duration(42.4), duration(210), duration(3900)
    ('42 s', '3.5 min', '1 h 05 min')
    """
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.1f} min"
    h, m = divmod(round(seconds / 60), 60)
    return f"{h} h {m:02d} min"


class NoProgress:
    """The silent reporter (tqdm's interface: ``update``, ``set_postfix``, ``close``)."""

    def update(self, k: int = 1) -> None:
        pass

    def set_postfix(self, **kw) -> None:
        pass

    def close(self) -> None:
        pass


class EpochLines(NoProgress):
    """One line per epoch on ``stream`` (standard error by default).

    >>> import io
    >>> out, now = io.StringIO(), iter([0.0, 6.0, 12.5, 13.0]).__next__
    >>> p = EpochLines(30, "train forbidden_zone", out, clock=now)
    >>> p.set_postfix(val_loss="0.412")
    >>> p.update(1); p.update(1); p.close()
    >>> print(out.getvalue(), end="")
    train forbidden_zone: epoch 1/30 val_loss 0.412 | 6.0 s/epoch, at most 2.9 min left
    train forbidden_zone: epoch 2/30 val_loss 0.412 | 6.2 s/epoch, at most 2.9 min left
    train forbidden_zone: done, 2 epochs in 13 s
    """

    def __init__(self, total: int, label: str = "fit", stream: TextIO | None = None,
                 clock: Callable[[], float] = time.perf_counter):
        self.total, self.label, self.stream, self.clock = total, label, stream, clock
        self.n, self.postfix, self.t0 = 0, {}, clock()

    def set_postfix(self, **kw) -> None:
        self.postfix = kw

    def _print(self, text: str) -> None:
        print(f"{self.label}: {text}", file=self.stream or sys.stderr, flush=True)

    def update(self, k: int = 1) -> None:
        self.n += k
        per = (self.clock() - self.t0) / self.n
        shown = " ".join(f"{key} {value}" for key, value in self.postfix.items())
        self._print(f"epoch {self.n}/{self.total} {shown} | {per:.1f} s/epoch, at most "
                    f"{duration(per * (self.total - self.n))} left")

    def close(self) -> None:
        self._print(f"done, {self.n} epochs in {duration(self.clock() - self.t0)}")


def epochs(total: int, progress: bool | str):
    """The reporter of a fit of at most ``total`` epochs: silent when ``progress`` is false, a
    tqdm bar on a terminal, else :class:`EpochLines` (``progress`` a string: the fit's label).

    >>> isinstance(epochs(5, False), NoProgress), type(epochs(5, "fit")).__name__
    (True, 'EpochLines')
    """
    if not progress:
        return NoProgress()
    label = progress if isinstance(progress, str) else "fit"
    if getattr(sys.stderr, "isatty", lambda: False)():
        from tqdm import tqdm

        return tqdm(total=total, desc=label, unit="epoch", leave=False)
    return EpochLines(total, label)
