"""The detector family registry (``nwnlib.detect.families``; issue 27 §3): every registered
family trains with the shared recipe (paper §III-E, §IV-B), round-trips fit -> save -> load ->
predict with identical predictions, has every hook, and an unknown family is an error naming
the known ones; ``detectors`` and the pipeline read the registry."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import torch

from nwnlib.data.generate import generate
from nwnlib.detect import detectors, families, train
from nwnlib.detect.detector_params import TrainConfig
from nwnlib.experiments import pipeline

#: the smallest model of any family (keys a family's configuration lacks are left out).
TINY = {"d_model": 16, "heads": 2, "layers": 1, "ff": 16, "head_hidden": 8, "place_dim": 4,
        "epochs": 1}
FAST = TrainConfig(epochs=1, threads=1, batch_size=16)


pytestmark = pytest.mark.usefixtures("torch_state")   # conftest.py


@pytest.fixture(scope="module")
def runs():
    d = generate("forbidden_zone", 40, seed=0)
    return d.trajectories, [int(r["label"]) for r in d.labels]


def tiny(fam: families.Family):
    names = {f.name for f in dataclasses.fields(fam.config)}
    return dataclasses.replace(fam.default(), **{k: v for k, v in TINY.items() if k in names})


@pytest.mark.parametrize("name", list(families.FAMILIES))
def test_every_family_round_trips_fit_save_load_predict(runs, name, tmp_path):
    trajs, y = runs
    fam = families.get(name)
    result = detectors.fit(trajs, y, tiny(fam), FAST)
    assert isinstance(result.model, fam.model) and isinstance(result.vocab, fam.vocabulary)
    assert families.of_model(result.model) is fam and len(result.history) == 1
    path = tmp_path / f"{name}.pt"
    detectors.save(path, result, FAST, {"case": "x"})
    ck = train.read_checkpoint(path)
    assert ck["format"] == fam.format and ck["extra"] == {"case": "x"}
    loaded = detectors.load(path)
    assert loaded.family == name and loaded.threshold == result.threshold
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # unseen moves or ids, encoded as unknown
        fresh = detectors.trained(result).predict(trajs)
        again = loaded.predict(trajs)
        explained = loaded.explain(trajs[:2])
    np.testing.assert_array_equal(fresh, again)
    assert fresh.shape == (len(trajs),) and ((0 <= fresh) & (fresh <= 1)).all()
    assert len(explained) == 2
    for a, b in zip(result.model.state_dict().values(), loaded.model.state_dict().values(),
                    strict=True):
        assert torch.equal(a, b)


@pytest.mark.parametrize("name", list(families.FAMILIES))
def test_family_fit_is_the_recipe(runs, name):
    """``Family.fit`` is ``train.run(train.prepare(recipe, ...))``: the same weights twice."""
    trajs, y = runs
    fam = families.get(name)
    a = fam.fit(trajs, y, tiny(fam), FAST)
    b = train.run(train.prepare(fam.recipe, trajs, y, tiny(fam), FAST))
    assert a.split == b.split and a.threshold == b.threshold and a.history == b.history
    for x, z in zip(a.model.state_dict().values(), b.model.state_dict().values(), strict=True):
        assert torch.equal(x, z)


def test_every_family_has_every_hook():
    assert list(families.FAMILIES)[0] == "paper"         # the default family
    formats, stems = set(), set()
    for name, fam in families.FAMILIES.items():
        assert fam.name == name
        assert dataclasses.is_dataclass(fam.config) and fam.configs
        assert all(isinstance(c, fam.config) for c in fam.configs.values())
        assert isinstance(fam.recipe, train.Recipe)
        for hook in ("vocabulary", "model", "lengths", "encode", "train_config"):
            assert callable(getattr(fam.recipe, hook)), (name, hook)
        for hook in ("predict", "explain"):
            assert callable(getattr(fam, hook)), (name, hook)
        assert isinstance(fam.model, type) and issubclass(fam.model, torch.nn.Module)
        assert callable(fam.vocabulary.from_dict)
        assert fam.params_key is None or fam.params_key in {
            f.name for f in dataclasses.fields(pipeline.load(scale="smoke"))}
        assert families.by_format(fam.format) is fam
        formats.add(fam.format)
        stems.add((fam.case_stem("c"), fam.published_stem))
    assert len(formats) == len(stems) == len(families.FAMILIES)   # no two share a file
    # every named configuration is one family's
    assert set(detectors.NAMES) == {k for f in families.FAMILIES.values() for k in f.configs}
    for name, config in detectors.NAMES.items():
        assert families.of_config(config).configs[name] == config


def test_unknown_family_is_an_error_naming_the_known_ones():
    known = ", ".join(families.FAMILIES)
    with pytest.raises(KeyError, match=f"unknown detector family 'gru' \\(families: {known}\\)"):
        families.get("gru")
    with pytest.raises(ValueError, match=f"unknown detector family 'gru' \\(families: {known}\\)"):
        pipeline.family_config(pipeline.load(scale="smoke"), "gru")
    with pytest.raises(TypeError, match="no detector family configures with a dict"):
        families.of_config({})
    assert pipeline.FAMILIES == tuple(families.FAMILIES)


def test_pipeline_names_and_configurations_come_from_the_registry():
    params = pipeline.load(scale="smoke")
    assert pipeline.family_config(params, "paper") is params.model
    assert pipeline.family_config(params, "team") is params.team
    assert [pipeline.case_stem(f, "recurrency") for f in ("paper", "team")] == [
        "recurrency", "team_recurrency"]
    assert [pipeline.published_stem(f) for f in ("paper", "team")] == ["published", "published_team"]


def test_a_checkpoint_of_another_family_is_an_error_naming_both(runs, tmp_path):
    trajs, y = runs
    team = families.get("team")
    path = tmp_path / "team.pt"
    team.save(path, team.fit(trajs, y, tiny(team), FAST))
    with pytest.raises(ValueError, match="not a paper detector checkpoint .format 'nwnlib-team-1'"
                                         ".*a team detector checkpoint, not the paper detector's"):
        families.get("paper").load(path)
    bad = tmp_path / "bad.pt"
    torch.save({"format": "nwnlib-gru-1"}, bad)
    with pytest.raises(ValueError, match="not a detector checkpoint .format 'nwnlib-gru-1'"):
        detectors.load(bad)
