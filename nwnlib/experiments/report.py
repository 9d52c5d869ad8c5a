"""The paper's tables beside ours: Table I (per case), Table II (ablations), the published-data
tables, as CSV and Markdown (paper §IV-B, Tables "Performance Metrics" and "Embedding Methods").

The paper's numbers are transcribed from ``paper.tex``. Tables are lists of rows (dicts); CSV and
Markdown are written atomically; :func:`readme_sync` copies the committed tables into the
README between ``<!-- table:NAME -->`` markers, so the README's numbers are never typed by hand.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..base.files import write_text_atomic

__all__ = ["ERRORS_COLUMNS", "LAYERS_COLUMNS", "METRICS", "PAPER_TABLE1", "PAPER_TABLE2",
           "errors_by_variant", "layers_table", "readme_sync", "table1", "table2", "to_csv",
           "to_markdown", "write_table"]

METRICS = ("accuracy", "precision", "recall", "f1")

# Table "Performance Metrics" of the paper: accuracy, precision, recall, F1 per case.
PAPER_TABLE1: dict[str, tuple[float, float, float, float]] = {
    "forbidden_zone": (0.996, 0.987, 0.999, 0.994),
    "sequentiality": (0.883, 0.836, 0.967, 0.906),
    "mutual_exclusion": (0.7833, 0.7186, 0.9408, 0.815),
    "conditional_access": (0.668, 0.645, 0.653, 0.647),
    "simultaneity": (0.826, 0.831, 0.894, 0.829),
    "recurrency": (0.807, 0.815, 0.835, 0.825),
    "low_level": (0.913, 0.917, 0.941, 0.923),
}

# Table "Performance Metrics for Different Embedding Methods" (simultaneity), by our config name.
PAPER_TABLE2: dict[str, tuple[float, float, float, float]] = {
    "onehot": (0.618, 0.587, 0.622, 0.593),
    "raw": (0.513, 0.531, 0.554, 0.511),
    "mean_pool": (0.821, 0.816, 0.885, 0.842),
    "reduced_heads": (0.803, 0.717, 0.756, 0.779),
    "increased_heads": (0.530, 0.543, 0.398, 0.421),
    "paper": (0.826, 0.831, 0.894, 0.829),
}

TABLE1_COLUMNS = ("case", "accuracy", "precision", "recall", "f1", "roc_auc", "n",
                  "paper_accuracy", "paper_precision", "paper_recall", "paper_f1",
                  "monitor_accuracy", "monitor_precision", "monitor_recall", "monitor_f1",
                  "team_f1", "team_roc_auc", "mined_f1", "mined_formula")
TABLE2_COLUMNS = ("ablation", "accuracy", "precision", "recall", "f1", "roc_auc", "n",
                  "paper_accuracy", "paper_precision", "paper_recall", "paper_f1")


def table1(results: Mapping[str, Mapping[str, Any]],
           mined: Mapping[str, Mapping[str, Any]] | None = None,
           team: Mapping[str, Mapping[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Table I rows from the train stage's results by case (in the paper's case order), with
    the team detector's test F1 and ROC AUC (the team stage's results on the same split) and
    the mine stage's test F1 and formula, where they exist (empty cells elsewhere).

    >>> m = {"accuracy": 1.0, "precision": 1.0, "recall": 1.0, "f1": 1.0, "roc_auc": 1.0, "n": 200}
    >>> mined = {"forbidden_zone": {"test": {"f1": 0.99}, "formula": "G !y6"}}
    >>> row = table1({"forbidden_zone": {"model": m, "monitor": m}}, mined)[0]
    >>> row["case"], row["f1"], row["paper_f1"], row["monitor_f1"], row["mined_f1"], row["mined_formula"]
    ('forbidden_zone', 1.0, 0.994, 1.0, 0.99, 'G !y6')
    """
    mined, team = mined or {}, team or {}
    order = [c for c in PAPER_TABLE1 if c in results] + [c for c in results if c not in PAPER_TABLE1]
    rows = []
    for case in order:
        r = results[case]
        paper = PAPER_TABLE1.get(case, (math.nan,) * 4)
        rows.append({"case": case, **{k: r["model"][k] for k in (*METRICS, "roc_auc", "n")},
                     **{f"paper_{k}": v for k, v in zip(METRICS, paper, strict=True)},
                     **{f"monitor_{k}": r["monitor"][k] for k in METRICS},
                     "team_f1": team[case]["model"]["f1"] if case in team else "",
                     "team_roc_auc": team[case]["model"]["roc_auc"] if case in team else "",
                     "mined_f1": mined[case]["test"]["f1"] if case in mined else "",
                     "mined_formula": mined[case]["formula"] if case in mined else ""})
    return rows


def table2(runs: Sequence[Mapping[str, Any]], paper_row: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Table II rows: the ablation runs (``pipeline.ablation_run``) in the paper's order, then the
    unablated model (``paper_row``, the train stage's result on the case), with the paper's numbers.

    >>> m = {"accuracy": 0.5, "precision": 0.5, "recall": 0.5, "f1": 0.5, "roc_auc": 0.5, "n": 200}
    >>> [r["ablation"] for r in table2([{"ablation": "raw", **m}, {"ablation": "onehot", **m}], {"model": m})]
    ['onehot', 'raw', 'paper']
    """
    order = list(PAPER_TABLE2)
    rows = sorted((r for r in runs if "ablation" in r), key=lambda r: order.index(r["ablation"]))
    rows = [*rows, {"ablation": "paper", **paper_row["model"]}]
    return [{"ablation": r["ablation"], **{k: r[k] for k in (*METRICS, "roc_auc", "n")},
             **{f"paper_{k}": v for k, v in zip(METRICS, PAPER_TABLE2[r["ablation"]], strict=True)}}
            for r in rows]


LAYERS_COLUMNS = ("layers", "val_loss", "val_f1", "val_accuracy", "epochs", "f1", "chosen")


def layers_table(runs: Sequence[Mapping[str, Any]]) -> tuple[list[dict[str, Any]], int]:
    """The choice of L: the ``layers_N`` runs by N, and the N of the least validation loss (the
    fewer layers on a tie); the test F1 is shown, never used.

    >>> rows, chosen = layers_table([{"layers": 2, "val_loss": 0.3, "val_f1": 0.9, "val_accuracy": 0.9,
    ...                               "epochs": 9, "f1": 0.8}, {"layers": 1, "val_loss": 0.4,
    ...                               "val_f1": 0.8, "val_accuracy": 0.8, "epochs": 7, "f1": 0.7}])
    >>> chosen, [r["chosen"] for r in rows]
    (2, ['', 'yes'])
    """
    rows = sorted((r for r in runs if "layers" in r), key=lambda r: r["layers"])
    if not rows:
        raise ValueError("no layers_N run to choose the number of layers from")
    chosen = min(rows, key=lambda r: (r["val_loss"], r["layers"]))["layers"]
    return [{**{k: r[k] for k in LAYERS_COLUMNS[:-1]}, "chosen": "yes" if r["layers"] == chosen else ""}
            for r in rows], chosen


ERRORS_COLUMNS = ("case", "variant", "label", "n", "wrong", "error_rate")


def errors_by_variant(case: str, variants: Sequence[str], y: Sequence[int],
                      predicted: Sequence[int]) -> list[dict[str, Any]]:
    """The test errors of one case's detector by the generator's kind of run (``labels.csv``'s
    ``variant``: ``normal``, runs of the normal mission; ``relabelled``, runs of the spurious
    mission that satisfy the normal one, labelled normal; ``spurious``; low_level's anomaly
    variants), normal kinds first, then by name.

    >>> rows = errors_by_variant("simultaneity", ["normal", "relabelled", "spurious", "relabelled"],
    ...                          [0, 0, 1, 0], [0, 1, 1, 1])
    >>> [(r["variant"], r["n"], r["wrong"], r["error_rate"]) for r in rows]
    [('normal', 1, 0, 0.0), ('relabelled', 2, 2, 1.0), ('spurious', 1, 0, 0.0)]
    """
    if not len(variants) == len(y) == len(predicted):
        raise ValueError(f"errors_by_variant({case!r}): {len(variants)} variants, {len(y)} labels "
                         f"and {len(predicted)} predictions")
    counts: dict[tuple[int, str], list[int]] = {}
    for v, label, pred in zip(variants, y, predicted, strict=True):
        c = counts.setdefault((int(label), str(v)), [0, 0])
        c[0] += 1
        c[1] += int(int(pred) != int(label))
    return [{"case": case, "variant": v, "label": label, "n": n, "wrong": wrong,
             "error_rate": wrong / n} for (label, v), (n, wrong) in sorted(counts.items())]


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3f}"
    return str(v).replace("|", "\\|")   # a formula's disjunction is not a column break


def to_csv(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """CSV text with a header; floats with 4 decimals (``nan`` when undefined)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([f"{r[c]:.4f}" if isinstance(r[c], float) else r[c] for c in columns])
    return buf.getvalue()


def to_markdown(rows: Sequence[Mapping[str, Any]], columns: Sequence[str],
                headers: Mapping[str, str] | None = None) -> str:
    """A Markdown table (floats with 3 decimals; ``|`` inside a cell escaped).

    >>> print(to_markdown([{"case": "x", "f1": 0.98765, "formula": "F a | G b"}],
    ...                   ["case", "f1", "formula"]), end="")
    | case | f1 | formula |
    |---|---|---|
    | x | 0.988 | F a \\| G b |
    """
    h = headers or {}
    lines = ["| " + " | ".join(h.get(c, c) for c in columns) + " |",
             "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_table(stem: str | Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str],
                markdown_columns: Sequence[str] | None = None) -> None:
    """Write ``<stem>.csv`` (every column) and ``<stem>.md`` (``markdown_columns``), atomically."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(stem.with_suffix(".csv"), to_csv(rows, columns))
    write_text_atomic(stem.with_suffix(".md"), to_markdown(rows, markdown_columns or columns))


_MARKER = re.compile(r"(<!-- table:(?P<name>[\w.-]+) -->\n)(?P<body>.*?)(<!-- /table -->)", re.S)


def readme_sync(readme: str | Path, figures: str | Path, check: bool = False) -> list[str]:
    """Replace the body between ``<!-- table:NAME -->`` and ``<!-- /table -->`` in ``readme`` by
    ``figures/NAME.md``; return the names that differed. ``check``: change nothing."""
    path = Path(readme)
    text = path.read_text(encoding="utf-8")
    stale: list[str] = []

    def sub(m: re.Match) -> str:
        body = (Path(figures) / f"{m['name']}.md").read_text(encoding="utf-8")
        if body != m["body"]:
            stale.append(m["name"])
        return m.group(1) + body + m.group(4)

    new = _MARKER.sub(sub, text)
    if stale and not check:
        write_text_atomic(path, new)
    return stale
