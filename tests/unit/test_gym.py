"""The Gymnasium API: gymnasium.make, check_env, and the vector env's same-step autoreset."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import amprl  # noqa: F401  (registers amprl/Humanoid-v0)


@pytest.mark.parametrize("task", ["style", "heading", "dribble"])
def test_single_env_passes_the_gymnasium_env_checker(task):
    env = gymnasium.make("amprl/Humanoid-v0", task=task, motion="builtin:walk", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded Box observations are by design
        check_env(env.unwrapped)
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs) and info["amp_obs"].shape == (210,)
    frame = env.render()
    assert frame.shape == (360, 480, 3) and frame.std() > 1
    env.close()


def test_single_env_reports_episode_end_and_waits_for_reset():
    env = gymnasium.make("amprl/Humanoid-v0", motion="builtin:walk", env_overrides={"episode_steps": 5})
    env.reset(seed=0)
    for _ in range(5):
        obs, r, terminated, truncated, info = env.step(np.zeros(28, dtype=np.float32))
    assert truncated and not terminated and info["episode"]["length"] == 5
    assert env.unwrapped.env.episode_step[0] == 5  # not auto-reset
    env.reset()
    assert env.unwrapped.env.episode_step[0] == 0


def test_vector_env_autoresets_in_the_same_step():
    venv = gymnasium.make_vec("amprl/Humanoid-v0", num_envs=6, vectorization_mode="vector_entry_point",
                              motion="builtin:walk", env_overrides={"episode_steps": 4})
    assert venv.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (6, venv.single_observation_space.shape[0])
    for _ in range(4):
        obs, r, te, tr, info = venv.step(venv.action_space.sample() * 0)
    assert (te | tr).all() and info["_final_obs"].all()
    assert not np.allclose(info["final_obs"], obs)  # final obs kept, new episode's obs returned
