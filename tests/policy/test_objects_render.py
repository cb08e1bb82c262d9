"""The object set, the renderer, the ``tars render`` handlers and the import boundaries."""

import argparse
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from policy.envs import env_id, scripted_policy
from policy.envs.commands import add_render_arguments, run_render
from policy.envs.objects import OBJECTS, TRAIN_OBJECT, add_object
from policy.envs.render import render_scene
from policy.envs.tasks import LiftEnv


def test_the_set_has_twenty_objects_including_a_bulb_and_an_apple():
    assert len(OBJECTS) >= 20
    assert TRAIN_OBJECT == "light_bulb" and "apple" in OBJECTS


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_each_object_fits_between_the_pads_and_clears_the_table(name):
    # Grasp width across the body y axis at the origin must be below the 90 mm opening; the
    # origin must sit far enough above the lowest point for the fingertips (12 mm below the
    # TCP) to clear the table; the mass must be plausible for a hand-held object.
    spec = mujoco.MjSpec()
    spec.option.gravity = [0, 0, 0]
    add_object(spec, OBJECTS[name])
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = model.body("object").id
    lows, highs = [], []
    for g in np.flatnonzero(model.geom_bodyid == body):
        rotation = data.geom_xmat[g].reshape(3, 3)
        centre = data.geom_xpos[g] + rotation @ model.geom_aabb[g, :3]
        half = np.abs(rotation) @ model.geom_aabb[g, 3:]
        lows.append(centre - half)
        highs.append(centre + half)
    low, high = np.min(lows, axis=0) - data.xpos[body], np.max(highs, axis=0) - data.xpos[body]
    assert high[1] - low[1] < 0.09
    assert -low[2] > 0.015
    assert 0.01 < model.body_mass[body] < 0.5


@pytest.mark.parametrize("name", ["apple", "hammer", "rock_a"])
def test_lift_works_on_held_out_objects(name):
    env = gym.make(env_id("Lift"), obs_mode="state", object_name=name)
    policy = scripted_policy(env)
    wins = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        assert set(env.unwrapped.object_contacts()) <= {"table"}
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy(obs))
            done = terminated or truncated
        wins += info["is_success"]
    assert wins >= 2


def test_render_shows_the_scene():
    env = LiftEnv(obs_mode="state", render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (180, 240, 3) and image.dtype == np.uint8
    small = render_scene(env.model, env.data, 64, 48)
    assert small.shape == (48, 64, 3)
    # Table, robot and background: many distinct colours, not a blank frame.
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50


def test_render_command_writes_a_strip(tmp_path, capsys):
    import cv2

    parser = argparse.ArgumentParser()
    add_render_arguments(parser)
    args = parser.parse_args(["--task", "Lift", "--seed", "1", "--out", str(tmp_path), "--frames", "4",
                              "--width", "64", "--height", "48"])
    assert run_render(args) == 0
    image = cv2.imread(str(tmp_path / "Lift_seed1.png"))
    assert image.shape[0] == 48 and image.shape[1] == 4 * (64 + 2)
    assert "succeeded" in capsys.readouterr().out
    with pytest.raises(ValueError, match="frames"):
        run_render(parser.parse_args(["--task", "Lift", "--out", str(tmp_path), "--frames", "1"]))
    with pytest.raises(ValueError, match="object"):
        run_render(parser.parse_args(["--task", "OpenDoor", "--out", str(tmp_path), "--object", "apple"]))


def test_core_packages_do_not_import_the_environments():
    code = ("import sys, fem, tactile, calibration; import policy; import policy.envs; "
            "bad = [m for m in sys.modules if m.startswith('policy.envs.') or m == 'mujoco']; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_every_object_starts_resting_on_the_table_untouched(name):
    env = LiftEnv(obs_mode="state", object_name=name)
    for seed in range(3):
        env.reset(seed=seed)
        assert set(env.object_contacts()) <= {"table"}
        assert all(c.dist > -1e-3 for c in env.data.contact[:env.data.ncon])
        # Settled: it no longer moves (m/s, rad/s).
        _, _, velocity = env._object_pose()
        assert np.linalg.norm(velocity[:3]) < 0.05

