"""The depth sensor's options: one record (agent.depth.DepthOptions) with its defaults in somgen.defaults,
converted at the edges (run_agent's, the environment's and train's keywords, the CLI's flags)."""
from __future__ import annotations

import inspect

import pytest
from envhelpers import rooms

from somgen import defaults as D
from somgen.agent.depth import DepthOptions, DepthSettings
from somgen.agent.run import run_agent
from somgen.capture.views import CaptureSettings
from somgen.env import SpotTheDifferenceEnv
from somgen.errors import SomgenError
from somgen.learn.train import train

DEFAULTS = {"sensor_range": D.SENSOR_RANGE, "depth_noise": D.DEPTH_NOISE, "depth_sigma": None,
            "image_size": D.DEPTH_IMAGE_SIZE}


@pytest.mark.parametrize("fn", [run_agent, SpotTheDifferenceEnv, train])
def test_every_entry_point_takes_the_defaults_of_the_one_record(fn):
    params = inspect.signature(fn).parameters
    assert {k: params[k].default for k in DEFAULTS} == DEFAULTS
    assert DepthOptions().keywords() == DEFAULTS


def test_the_range_is_one_field_that_the_depth_mapper_reads():
    import dataclasses

    opts = DepthOptions("gaussian", 0.05, 32, 2.0)
    assert "map_range" not in [f.name for f in dataclasses.fields(DepthOptions)]
    assert opts.sensor_range == opts.settings().map_range == 2.0


def test_the_cli_flags_default_to_the_record():
    from somgen.cli import cli

    flags = {p.name: p.default for p in cli.commands["agent"].params}
    assert {k: flags[k] for k in DEFAULTS} == DEFAULTS == {k: {p.name: p.default for p in cli.commands["train"].params}[k]
                                                            for k in DEFAULTS}


def test_options_become_the_sensor_settings_on_a_som():
    som_meta = {"capture": {**CaptureSettings().to_dict(), "hfov": 79.0, "width": 40, "height": 30}}
    kinect = DepthOptions("kinect", None, 64, 3.0).settings(som_meta)
    assert kinect == DepthSettings(CaptureSettings(hfov=79.0, width=64, height=64), 3.0, "kinect", 0.0075)
    assert DepthOptions(image_size=None).settings(som_meta).capture == CaptureSettings(hfov=79.0, width=40, height=30)
    assert DepthOptions().settings().to_dict() == DepthSettings(CaptureSettings(width=128, height=128)).to_dict()
    with pytest.raises(SomgenError, match="unknown depth noise 'salt'"):
        DepthOptions("salt").settings()


def test_the_environment_keeps_its_keywords_as_the_record(tmp_path):
    opts = DepthOptions("gaussian", 0.05, 32, 2.0)
    env = SpotTheDifferenceEnv(rooms(tmp_path), **opts.keywords())
    assert env.depth == opts
    with pytest.raises(SomgenError, match="unknown depth noise 'salt'"):
        SpotTheDifferenceEnv(rooms(tmp_path / "b"), sensor="depth", depth_noise="salt")
