"""The class-id features extractor: one-hot, never brightness; it runs under SB3's PPO."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

import offroad_sim
from offroad_sim.classes import NUM_CLASSES
from offroad_sim.learn import ClassIdExtractor


def test_extractor_one_hots_class_ids():
    space = gym.spaces.Box(0, 255, (2, 16, 16), np.uint8)  # two stacked label maps, channel first
    ext = ClassIdExtractor(space, features_dim=8)
    first = ext.cnn.net[0]
    assert first.in_channels == 2 * NUM_CLASSES
    ids = torch.zeros(1, 2, 16, 16)
    ids[0, 0, :, :8] = 5.0
    ids[0, 1] = 7.0
    seen = {}
    hook = first.register_forward_hook(lambda _m, inp, _out: seen.update(x=inp[0]))  # returns None
    ext(ids)
    hook.remove()
    x = seen["x"][0]
    assert x.shape == (2 * NUM_CLASSES, 16, 16)
    assert torch.all(x.sum(0) == 2)  # one hot per frame
    assert torch.all(x[5, :, :8] == 1) and torch.all(x[0, :, 8:] == 1)
    assert torch.all(x[NUM_CLASSES + 7] == 1)
    # Ids scaled as brightness (/255) would all one-hot to class 0: the features would not change.
    assert not torch.allclose(ext(ids), ext(ids / 255.0))


def test_dict_observation_concatenates_the_state():
    space = gym.spaces.Dict(
        {
            "labels": gym.spaces.Box(0, 255, (16, 16, 1), np.uint8),  # channel last is accepted
            "state": gym.spaces.Box(-1, 1, (3,), np.float32),
        }
    )
    ext = ClassIdExtractor(space, features_dim=4)
    obs = {
        "labels": torch.full((2, 16, 16, 1), 2.0),
        "state": torch.tensor([[0.0, 0.0, 0.0], [1.0, -1.0, 1.0]]),
    }
    out = ext(obs)
    assert out.shape == (2, 4)
    assert not torch.allclose(out[0], out[1])  # the state reaches the features


def test_ppo_trains_on_label_maps_with_policy_kwargs(tmp_path):
    from stable_baselines3 import PPO

    env = gym.make(offroad_sim.ENV_ID, obs_type="labels", camera_width=32, camera_height=32)
    model = PPO(
        "CnnPolicy",
        env,
        policy_kwargs=offroad_sim.policy_kwargs(),
        n_steps=64,
        batch_size=32,
        n_epochs=1,
        seed=0,
    )
    assert isinstance(model.policy.features_extractor, ClassIdExtractor)
    assert model.policy.normalize_images is False
    model.learn(128)
    model.save(tmp_path / "ppo")
    loaded = PPO.load(tmp_path / "ppo", device="cpu")
    obs, _ = env.reset(seed=1)
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_allclose(a1, a2)
    env.close()
