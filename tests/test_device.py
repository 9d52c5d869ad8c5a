"""The training device (issue 20): ``train.device: auto | cpu | cuda``. CI has no GPU, so the
CUDA path is checked where it can be without one: the device names, the batches' move (on
torch's ``meta`` device, which holds shapes and no data) and a fitted model handed back on the
CPU whatever device trained it."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from nwnlib.data.generate import generate
from nwnlib.detect import team, train
from nwnlib.detect.detector_params import CONFIGS, TeamConfig, TrainConfig
from nwnlib.detect.encoding import Vocabulary, encode
from nwnlib.detect.state import StateVocabulary, encode_states

META = torch.device("meta")
TINY = dataclasses.replace(CONFIGS["paper"], d_model=16, heads=2, layers=1, ff=32, head_hidden=16)


@pytest.fixture(scope="module")
def runs():
    d = generate("forbidden_zone", 60, seed=4)
    return d.trajectories, [int(r["label"]) for r in d.labels]


def test_an_unknown_device_is_an_error_naming_it():
    with pytest.raises(ValueError, match="train.device must be one of auto, cpu, cuda, got 'tpu'"):
        TrainConfig(device="tpu")
    with pytest.raises(ValueError, match="'gpu'"):
        train.resolve_device("gpu")


def test_auto_is_cuda_exactly_when_torch_sees_one():
    assert train.resolve_device("cpu") == torch.device("cpu")
    cuda = torch.cuda.is_available()
    assert train.resolve_device("auto").type == ("cuda" if cuda else "cpu")
    if cuda:
        assert train.resolve_device("cuda").type == "cuda"
    else:
        with pytest.raises(ValueError, match="sees no CUDA device"):
            train.resolve_device("cuda")


def test_every_tensor_of_a_batch_moves_but_the_packed_lengths(runs):
    trajs, y = runs
    b = train.to_device(encode(trajs[:5], Vocabulary.fit(trajs)), META)
    assert {getattr(b, f.name).device.type for f in dataclasses.fields(b)} == {"meta"}
    sb = encode_states(trajs[:5], StateVocabulary.fit(trajs, [v == 0 for v in y]))
    moved = train.to_device(sb, META)
    assert moved.places.device.type == moved.feats.device.type == moved.mask.device.type == "meta"
    assert moved.lengths is sb.lengths and moved.lengths.device.type == "cpu"
    assert train.to_device([(1, sb.mask)], META)[0][1].device.type == "meta"


@pytest.mark.parametrize("family", ["paper", "team"])
def test_a_fitted_model_comes_back_on_the_cpu_and_auto_trains_as_cpu_here(runs, family):
    trajs, y = runs
    got = {}
    for device in ("auto", "cpu"):
        tc = TrainConfig(epochs=2, threads=1, device=device)
        if family == "paper":
            r = train.fit(trajs, y, TINY, tc)
        else:
            r = team.fit(trajs, y, TeamConfig(d_model=16, epochs=2), tc)
        assert {p.device.type for p in r.model.parameters()} == {"cpu"}
        got[device] = {k: v.clone() for k, v in r.model.state_dict().items()}
    if not torch.cuda.is_available():   # auto is the CPU: the same bytes
        assert all(torch.equal(got["auto"][k], got["cpu"][k]) for k in got["cpu"])
