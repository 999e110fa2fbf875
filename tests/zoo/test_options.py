"""Option validation and `zoo list` data: torch-free, so these run without torch."""
from __future__ import annotations

import subprocess
import sys

import pytest

from gideon_deploy.errors import BadInputError
from gideon_deploy.zoo import list_models, parse_options
from gideon_deploy.zoo.options import DEFAULT_BLOCKS, GideonOptions, options_json


def test_defaults_are_the_papers_model():
    opts = parse_options("gideon")
    assert opts == GideonOptions()
    assert (opts.norm, opts.act, opts.desc_dim, opts.height, opts.width) == ("affine", "relu", 64, 192, 256)
    assert opts.blocks == DEFAULT_BLOCKS


def test_block_list_from_string_and_sequence():
    assert parse_options("gideon", blocks="conv, Residual,bottleneck,inception").blocks == (
        "conv", "residual", "bottleneck", "inception")
    assert parse_options("gideon", blocks=["conv"]).blocks == ("conv",)


def test_string_values_are_parsed_as_integers():
    opts = parse_options("gideon", desc_dim="256", height="64", width="96", seed="7")
    assert (opts.desc_dim, opts.height, opts.width, opts.seed) == (256, 64, 96, 7)


@pytest.mark.parametrize("name, options, fragment", [
    ("gideon", {"norm": "bn"}, "--norm 'bn': choose one of affine, batchnorm"),
    ("gideon", {"act": "gelu"}, "--act 'gelu'"),
    ("gideon", {"desc_dim": 7}, "--desc-dim 7: must be in 8..512"),
    ("gideon", {"desc_dim": 513}, "--desc-dim 513"),
    ("gideon", {"desc_dim": "x"}, "expected an integer"),
    ("gideon", {"height": 100}, "multiple of 8"),
    ("gideon", {"width": 0}, "--width 0"),
    ("gideon", {"channels": 20}, "--channels 20"),
    ("gideon", {"blocks": "conv,transformer"}, "unknown block 'transformer'"),
    ("gideon", {"blocks": ""}, "at least one block"),
    ("superpoint", {"norm": "affine"}, "has no option --norm"),
    ("superpoint", {"desc_dim": 64}, "has no option --desc-dim"),
    ("nope", {}, "unknown zoo model 'nope'; choose one of: gideon, superpoint"),
])
def test_bad_options_are_bad_input(name, options, fragment):
    with pytest.raises(BadInputError) as info:
        parse_options(name, **options)
    assert fragment in info.value.message


def test_none_means_default():
    assert parse_options("superpoint", height=None, weights=None) == parse_options("superpoint")


def test_options_json_is_stable():
    text = options_json(parse_options("gideon", blocks="conv,residual"))
    assert text.startswith('{"act":"relu","blocks":["conv","residual"],"channels":96,')


def test_list_models_names_descriptions_defaults():
    rows = list_models()
    assert [r[0] for r in rows] == ["gideon", "superpoint"]
    assert "--desc-dim 64" in rows[0][2] and "--blocks inception,residual,inception,residual" in rows[0][2]
    assert "MagicLeap" in rows[1][1]


def test_zoo_package_does_not_import_torch():
    code = ("import sys, gideon_deploy.zoo, gideon_deploy.cli; "
            "gideon_deploy.zoo.parse_options('gideon', blocks='conv'); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)
