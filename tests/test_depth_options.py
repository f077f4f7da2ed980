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


def test_none_options_are_the_soms_camera_everywhere(tmp_path, monkeypatch):
    """``depth_sensor(options=None)``, ``run_plugin_episode(depth=None)`` and the environment's
    ``image_size=None`` all mean :data:`SOM_CAMERA` (before: a plug-in episode's None was a 128 x 128 image)."""
    import somgen.env
    from somgen.agent import depth as depth_module
    from somgen.agent.plugins import run_plugin_episode

    assert depth_module.SOM_CAMERA.image_size is None and depth_module.SOM_CAMERA.noise == "none"
    assert depth_module.options_or_som_camera(None) is depth_module.SOM_CAMERA
    seen: list = []                                  # depth_sensor(options=None) builds the SOM camera's sensor
    monkeypatch.setattr(depth_module, "load_caster", lambda *a, **k: seen.append("caster") or None)
    monkeypatch.setattr(depth_module, "DepthSensor", lambda caster, floor_y, settings: seen.append(settings) or "sensor")
    monkeypatch.setattr("somgen.som.io.read_attrs", lambda path: {})
    assert depth_module.depth_sensor("scene.glb", "som.h5", options=None) == "sensor"
    assert seen[-1] == depth_module.SOM_CAMERA.settings({})
    made: list[dict] = []

    class Stop(Exception):
        pass

    def record(*args, **kwargs):
        made.append(kwargs)
        raise Stop

    policy = tmp_path / "still.py"
    policy.write_text("class Still:\n    def act(self, observation):\n        return 0\n")
    monkeypatch.setattr(somgen.env, "SpotTheDifferenceEnv", record)
    with pytest.raises(Stop):
        run_plugin_episode(f"{policy}:Still", {"info": {}}, "a/som.h5", "a/v.h5", "oracle", 5, 0,
                           sensor="depth", depth=None)
    assert {k: made[0][k] for k in DEFAULTS} == DepthOptions(image_size=None).keywords()
    monkeypatch.undo()
    env = SpotTheDifferenceEnv(rooms(tmp_path), sensor="depth", image_size=None)
    assert env.depth == depth_module.SOM_CAMERA


def test_options_convert_their_fields_once_for_every_caller():
    """DepthOptions makes the image side an int (None stays: the SOM's camera) and the range a float, so that
    run_agent, train and the environment pass their keywords straight through (None included)."""
    assert DepthOptions(image_size="64", sensor_range="3").image_size == 64
    assert DepthOptions(image_size=None).image_size is None and DepthOptions(sensor_range=2).sensor_range == 2.0
    with pytest.raises(ValueError):
        DepthOptions(image_size="big")
