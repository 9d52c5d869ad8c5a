"""params.yaml as typed dataclasses: the shipped file loads, bad keys and types are named."""

from __future__ import annotations

from pathlib import Path

import pytest

from nwnlib import env
from nwnlib.core.env import YamlFileError
from nwnlib.experiments.config import ConfigError, Params, from_mapping, load_params

ROOT = Path(__file__).resolve().parents[1]


def test_repo_params_load_and_name_a_shipped_environment():
    params = load_params(ROOT / "params.yaml")
    assert params.scale in ("full", "smoke")
    assert isinstance(params.seed, int)
    assert env.load(params.environment.name).name == params.environment.name


def test_defaults():
    assert from_mapping(Params, {}) == Params()


@pytest.mark.parametrize(("data", "key", "fragment"), [
    ({"scale": "huge"}, "scale", "expected one of ['full', 'smoke']"),
    ({"seed": "0"}, "seed", "expected int"),
    ({"seed": True}, "seed", "expected int"),
    ({"environment": {"nmae": "x"}}, "environment.nmae", "unknown key (expected one of: name)"),
    ({"environment": "shopping_mall"}, "environment", "expected a mapping"),
    ({"extra": 1}, "extra", "unknown key"),
])
def test_bad_values_name_the_key(data, key, fragment):
    with pytest.raises(ConfigError) as exc:
        from_mapping(Params, data, "params.yaml")
    assert exc.value.key == key
    assert str(exc.value).startswith(f"params.yaml: {key}: ")
    assert fragment in str(exc.value)


def test_load_params_file_errors(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("scale: smoke\nseed: [1\n")
    with pytest.raises(YamlFileError, match=r"params\.yaml: invalid YAML at line 3, column 1: "):
        load_params(p)
    p.write_text("scale: smoke\nseed: 1\nscale: full\n")   # not the last value silently kept
    with pytest.raises(YamlFileError, match=r"params\.yaml: invalid YAML at line 3, column 1: "
                                            r"duplicate key "
                                            r"'scale' \(first at line 1\)"):
        load_params(p)
    p.write_text("scale: smoke\nenvironment: {name: shopping_mall, size: 3}\n")
    with pytest.raises(ConfigError, match=r"params\.yaml: environment\.size: unknown key"):
        load_params(p)


def test_the_message_of_a_located_error_is_file_key_why():
    err = ConfigError("params.yaml", "mine.budget", "expected a number, got 'x'")
    assert (str(err), err.source, err.key, err.message) == (
        "params.yaml: mine.budget: expected a number, got 'x'", "params.yaml", "mine.budget",
        "expected a number, got 'x'")
    assert str(ConfigError("params.yaml", "", "not UTF-8 text (byte 3)")) == \
        "params.yaml: not UTF-8 text (byte 3)"
