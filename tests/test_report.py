"""Reports (issue 7): the paper's numbers as transcribed in ``nwnlib.experiments.report`` against the
paper's LaTeX tables (parsed independently), Table I/II rows and their CSV/Markdown, the README
blocks copied from the committed tables, and the smoke sizes of ``params.yaml``."""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path

import pytest

from nwnlib import report
from nwnlib.data.cases import CASES
from nwnlib.experiments.config import ConfigError, Params, from_mapping, load_params, scaled

ROOT = Path(__file__).resolve().parents[1]
TEX = (Path(__file__).parent / "data" / "paper_tables.tex").read_text()
PAPER_CASE = {"Forbidden Zone": "forbidden_zone", "Sequentiality": "sequentiality",
              "Mutual Exclusion": "mutual_exclusion", "Conditional Access": "conditional_access",
              "Simultaneity": "simultaneity", "Recurrency": "recurrency", "Low-Level": "low_level"}
PAPER_METHOD = {"Simple Embedding": "onehot", "Raw Embedding": "raw", "Mean Pooling": "mean_pool",
                "Reduced Multi-Head": "reduced_heads", "Increased Multi-Head": "increased_heads",
                "Ours": "paper"}


def _rows(tex: str) -> dict[str, tuple[float, ...]]:
    out = {}
    for line in tex.splitlines():
        cells = [re.sub(r"\\textbf\{(.*?)\}", r"\1", c).strip() for c in line.rstrip("\\ ").split("&")]
        if len(cells) == 5:
            try:
                out[cells[0]] = tuple(float(c) for c in cells[1:])
            except ValueError:
                continue  # the header
    return out


def test_table1_numbers_are_the_papers():
    parsed = _rows(TEX[:TEX.index("Embedding Methods")])
    assert {PAPER_CASE[k]: v for k, v in parsed.items()} == report.PAPER_TABLE1
    assert list(report.PAPER_TABLE1) == list(CASES)


def test_table2_numbers_are_the_papers():
    parsed = _rows(TEX[TEX.index("Embedding Methods"):])
    assert {PAPER_METHOD[k]: v for k, v in parsed.items()} == report.PAPER_TABLE2


def _metrics(f1: float) -> dict:
    return {"accuracy": f1, "precision": f1, "recall": f1, "f1": f1, "roc_auc": f1, "n": 200}


def test_table1_rows_in_the_papers_case_order_with_every_column():
    results = {c: {"model": _metrics(0.5), "monitor": _metrics(1.0)} for c in reversed(CASES)}
    rows = report.table1(results)
    assert [r["case"] for r in rows] == list(CASES)
    assert all(set(r) == set(report.TABLE1_COLUMNS) for r in rows)
    text = report.to_csv(rows, report.TABLE1_COLUMNS)
    parsed = list(csv.DictReader(io.StringIO(text)))
    assert list(parsed[0]) == list(report.TABLE1_COLUMNS)
    assert parsed[1]["paper_f1"] == "0.9060" and parsed[1]["monitor_f1"] == "1.0000"


def test_table2_puts_the_paper_row_last():
    runs = [{"ablation": "raw", **_metrics(0.5)}, {"layers": 1, **_metrics(0.7)},
            {"ablation": "onehot", **_metrics(0.6)}]
    out = report.table2(runs, {"model": _metrics(0.8)})
    assert [r["ablation"] for r in out] == ["onehot", "raw", "paper"]   # layers runs left out
    assert out[1]["paper_f1"] == 0.511 and out[2]["f1"] == 0.8
    assert all(set(r) == set(report.TABLE2_COLUMNS) for r in out)


def _layers(n: int, val_loss: float) -> dict:
    return {"layers": n, "val_loss": val_loss, "val_f1": 0.5, "val_accuracy": 0.5, "epochs": 3,
            "f1": 1.0 - val_loss}


def test_layers_are_chosen_on_validation_loss_fewer_on_a_tie():
    rows, chosen = report.layers_table([_layers(3, 0.2), _layers(1, 0.3), _layers(2, 0.2)])
    assert chosen == 2 and [r["layers"] for r in rows] == [1, 2, 3]
    assert [r["chosen"] for r in rows] == ["", "yes", ""]
    # the test F1 never decides: a better test F1 on more validation loss loses
    rows, chosen = report.layers_table([{**_layers(1, 0.31), "f1": 0.99}, _layers(2, 0.3)])
    assert chosen == 2
    with pytest.raises(ValueError, match="no layers_N run"):
        report.layers_table([{"ablation": "raw", **_metrics(0.5)}])


def test_markdown_and_csv_of_undefined_values():
    rows = [{"case": "x", "f1": math.nan}]
    assert "| x | nan |" in report.to_markdown(rows, ["case", "f1"])
    assert report.to_csv(rows, ["case", "f1"]).splitlines()[1] == "x,nan"


def test_readme_sync_replaces_only_the_marked_blocks(tmp_path):
    (tmp_path / "t.md").write_text("| a |\n|---|\n| 1 |\n")
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- table:t -->\nold\n<!-- /table -->\nrest\n")
    assert report.readme_sync(readme, tmp_path, check=True) == ["t"]
    assert "old" in readme.read_text()
    assert report.readme_sync(readme, tmp_path) == ["t"]
    assert readme.read_text() == "intro\n<!-- table:t -->\n| a |\n|---|\n| 1 |\n<!-- /table -->\nrest\n"
    assert report.readme_sync(readme, tmp_path) == []


def test_readme_tables_are_the_committed_figures():
    """The README's and docs/'s tables are the committed figures/NAME.md (make readme-tables)."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for page in pages:
        stale = report.readme_sync(page, ROOT / "figures", check=True)
        assert stale == [], f"{page.name}: tables differ from figures/: {stale} (make readme-tables)"
    assert "<!-- table:table1 -->" in (ROOT / "README.md").read_text()
    marked = {m["name"] for p in pages for m in report._MARKER.finditer(p.read_text())}
    assert {"table1", "mined", "table2", "published", "published_team"} <= marked


def _columns(line: str) -> int:
    return len(re.findall(r"(?<!\\)\|", line)) - 1


def test_every_committed_table_row_has_its_header_s_columns():
    """A ``|`` inside a cell (a learned formula's disjunction) is escaped, so no row of a
    committed Markdown table, or of its copies in README.md and docs/, gains a column."""
    assert _columns(report.to_markdown([{"f": "a | b"}], ["f"]).splitlines()[2]) == 1
    pages = [*sorted((ROOT / "figures").glob("*.md")), ROOT / "README.md",
             *sorted((ROOT / "docs").glob("*.md"))]
    bad = []
    for page in pages:
        header = None
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if not line.startswith("|"):
                header = None
            elif header is None:
                header = _columns(line)
            elif _columns(line) != header:
                bad.append(f"{page.relative_to(ROOT)}:{n}: {_columns(line)} columns, header {header}")
    assert bad == [], "\n".join(bad)


def test_params_yaml_loads_and_smoke_shrinks_every_size():
    p = load_params(ROOT / "params.yaml")
    s = scaled(Params(**{**p.__dict__, "scale": "smoke"}))
    assert s.cases.n == p.smoke.n < p.cases.n
    assert s.train.epochs == p.smoke.epochs < p.train.epochs and s.train.threads == p.smoke.threads
    assert s.lowlevel.repeats == p.smoke.repeats < p.lowlevel.repeats
    assert s.published_limit == p.smoke.published_limit and p.published_limit is None
    assert s.beyond.held_out_n == s.beyond.cross_n == p.smoke.n < p.beyond.cross_n
    assert s.ablation.epochs == min(p.smoke.epochs, p.ablation.epochs)
    assert p.ablation.epochs <= p.train.epochs
    assert list(p.cases.names) == list(CASES)


def test_pipeline_load_names_a_bad_scale(tmp_path):
    from nwnlib import pipeline

    f = tmp_path / "params.yaml"
    f.write_text("scale: smoke\n")
    with pytest.raises(ValueError, match="scale: expected 'full' or 'smoke', got 'tiny'"):
        pipeline.load(f, "tiny")
    f.write_text("scale: huge\n")
    with pytest.raises(ConfigError, match="params.yaml: scale: expected one of"):
        pipeline.load(f)


@pytest.mark.parametrize("section, value, message", [
    ("cases", {"names": ["forbiden_zone"]}, "unknown case 'forbiden_zone'"),
    ("cases", {"n": 7}, "even number"),
    ("ablation", {"configs": ["mean"]}, "unknown ablation 'mean'"),
    ("ablation", {"layers": [0]}, "positive"),
    ("ablation", {"epochs": 0}, "at least 1"),
    ("published", {"relabel": ["4"]}, "no known normal mission for Dataset4"),
    ("published", {"datasets": ["1", "2"], "relabel": ["1", "3"]}, "Dataset3 is not in datasets"),
    ("smoke", {"epoch": 1}, "unknown key"),
    ("beyond", {"cross_n": 7}, "even number"),
    ("parallel", {"workers": 0}, "params.yaml: parallel: workers must be at least 1, got 0"),
    ("parallel", {"wrokers": 2}, "parallel.wrokers: unknown key"),
    ("parallel", {"threads": 0}, "params.yaml: parallel: threads must be at least 1, got 0"),
    ("train", {"device": "tpu"}, "params.yaml: train: train.device must be one of auto, cpu, cuda"),
])
def test_new_sections_reject_bad_values(section, value, message):
    with pytest.raises(ConfigError, match=message):
        from_mapping(Params, {section: value}, "params.yaml")


def test_published_files_are_read_once_for_both_cells(tmp_path, monkeypatch):
    """Notebook 06 reads each published file once (``pipeline.published_files``) and hands it to
    the replay and the training cells; the replay of pre-read files equals the replay that reads
    them itself, and absent data is said, not guessed."""
    import dataclasses
    import shutil

    from nwnlib import pipeline, trajlog

    sample = Path(__file__).parent / "data" / "authors" / "Dataset1_noisy_first300.txt"
    for name in ("Dataset1_noisy.txt", "Testset1_noisy.txt"):
        shutil.copy(sample, tmp_path / name)
    p = pipeline.load(ROOT / "params.yaml", "smoke")
    p = dataclasses.replace(p, published=dataclasses.replace(
        p.published, data=str(tmp_path), datasets=("1",), relabel=("1",)))
    reads = []
    real_read = trajlog.read
    monkeypatch.setattr(trajlog, "read", lambda path: reads.append(Path(path).name) or real_read(path))
    files = pipeline.published_files(p)
    assert sorted(files) == ["Dataset1_noisy", "Testset1_noisy"]
    assert sorted(reads) == ["Dataset1_noisy.txt", "Testset1_noisy.txt"]
    trajs, segs = files["Dataset1_noisy"]
    assert len(trajs) == sum(b - a for a, b, _, _ in segs) > 0
    assert trajs[0] == real_read(sample)[0]
    given = pipeline.replay_published(p, files=files)
    assert len(reads) == 2                        # nothing read again
    assert given == pipeline.replay_published(p)  # which reads the files itself
    assert len(reads) == 4
    assert {r["file"] for r in given} == {"Dataset1_noisy", "Testset1_noisy"}

    absent = dataclasses.replace(p, published=dataclasses.replace(p.published,
                                                                  data=str(tmp_path / "none")))
    assert pipeline.published_files(absent) is None
    assert pipeline.published(absent)["available"] is False
    with pytest.raises(FileNotFoundError, match="published.data: no directory"):
        pipeline.replay_published(absent)


def _dataset2():
    """100 runs of the authors' Dataset2 (50 normal, 50 spurious) as its file and its test set,
    and the smoke parameters that train on them alone."""
    import dataclasses

    from nwnlib import pipeline, trajlog

    data = Path(__file__).parent / "data" / "authors"
    trajs = (trajlog.read(data / "Dataset2_normal_0-49.txt")
             + trajlog.read(data / "Dataset2_spurious_1000-1049.txt"))
    segs = [(0, 50, 0, "normal"), (50, 100, 1, "spurious")]
    files = {"Dataset2_noisy": (trajs, segs), "Testset2_noisy": (trajs, segs)}
    p = pipeline.load(ROOT / "params.yaml", "smoke")
    p = dataclasses.replace(p, published=dataclasses.replace(p.published, datasets=("2",),
                                                             relabel=("2",)))
    return files, p


def test_a_replay_that_agrees_with_the_readme_reuses_its_fit(monkeypatch):
    """Dataset2's replay labels are its README labels: one fit serves both rows (``fit_of``);
    labels that differ in one run train a second model."""

    from nwnlib import pipeline

    files, p = _dataset2()
    fits = []
    real_fit_many = pipeline.fit_many
    monkeypatch.setattr(pipeline, "fit_many",
                        lambda tasks, *a, **k: fits.extend(tasks) or real_fit_many(tasks, *a, **k))
    rows = pipeline.published(p, files=files)["rows"]
    assert len(fits) == 1 and [(r["labels"], r["fit_of"]) for r in rows] == [
        ("readme", "readme"), ("replay", "readme")]
    strip = [{k: v for k, v in r.items() if k != "labels"} for r in rows]
    assert strip[0] == strip[1] and rows[0]["spurious"] == 50

    real_labels = pipeline.published_labels

    def one_differs(k, t, s, relabel):
        y = real_labels(k, t, s, relabel)
        return [1 - y[0], *y[1:]] if relabel else y

    monkeypatch.setattr(pipeline, "published_labels", one_differs)
    fits.clear()
    rows = pipeline.published(p, files=files)["rows"]
    assert len(fits) == 2 and [r["fit_of"] for r in rows] == ["readme", "replay"]
    assert rows[1]["spurious"] == 51


def test_two_workers_give_the_rows_of_one(monkeypatch):
    """``parallel.workers`` trades wall time only: two fits in two worker processes give the rows
    (held-out and test metrics, epochs, splits) of the same fits one after the other."""
    import dataclasses

    from nwnlib import pipeline
    from nwnlib.experiments.config import ParallelParams

    files, p = _dataset2()
    real_labels = pipeline.published_labels
    monkeypatch.setattr(pipeline, "published_labels",   # two different fits
                        lambda k, t, s, relabel: [1 - v if relabel and i < 3 else v
                                                  for i, v in enumerate(real_labels(k, t, s, relabel))])
    got = {}
    for workers in (1, 2):
        q = dataclasses.replace(p, parallel=ParallelParams(workers=workers))
        got[workers] = [{k: v for k, v in r.items() if k != "train_seconds"}
                        for r in pipeline.published(q, files=files)["rows"]]
    assert [r["fit_of"] for r in got[1]] == ["readme", "replay"]
    assert got[2] == got[1]


def test_published_fits_run_on_parallel_threads(monkeypatch):
    """Fits side by side run on ``parallel.threads`` threads each, not ``train.threads``: the
    tasks handed to ``fit_many`` carry it, and the number of workers asked for."""
    import dataclasses

    from nwnlib import pipeline
    from nwnlib.experiments.config import ParallelParams

    files, p = _dataset2()
    p = dataclasses.replace(p, train=dataclasses.replace(p.train, threads=2),
                            parallel=ParallelParams(workers=3, threads=1, backend="dask",
                                                     scheduler="tcp://127.0.0.1:1"))
    seen = []

    def capture(tasks, workers, progress, backend, scheduler):   # the backend passed on
        seen.append(([t.train for t in tasks], workers, backend, scheduler))
        raise KeyboardInterrupt   # the tasks are all this test needs

    monkeypatch.setattr(pipeline, "fit_many", capture)
    with pytest.raises(KeyboardInterrupt):
        pipeline.published(p, files=files)
    (trains, workers, backend, scheduler), = seen
    assert (backend, scheduler) == ("dask", "tcp://127.0.0.1:1")
    assert workers == 3 and trains and {t.threads for t in trains} == {1}
    assert {dataclasses.replace(t, threads=2) for t in trains} == {p.train}
    with pytest.raises(ValueError, match="workers must be at least 1, got 0"):
        ParallelParams(workers=0)
