from __future__ import annotations

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from sim_client.gym_env import NavigationEnv, register_env


def test_passes_gymnasiums_environment_checker() -> None:
    env = gym.make(register_env(), arena="eval_sparse")
    check_env(env.unwrapped)
    env.close()


def test_spaces_and_episode() -> None:
    env = NavigationEnv("empty")
    obs, _ = env.reset(seed=3)
    assert obs.dtype == np.float32
    assert obs.shape == (7,)
    assert env.observation_space.contains(obs)
    total, done = 0.0, False
    steps = 0
    while not done:
        goal_angle = float(obs[6])
        obs, reward, terminated, truncated, _info = env.step(
            np.array([np.clip(goal_angle / 90.0, -1, 1)], np.float32)
        )
        total += float(reward)
        done = terminated or truncated
        steps += 1
    assert terminated
    assert total > 100.0
    again, _ = env.reset(seed=3)
    assert np.array_equal(again, env.reset(seed=3)[0])


def test_a_bare_instance_warns_only_that_it_has_no_spec() -> None:
    """docs/simulator.md said "without warnings" of ``check_env(NavigationEnv())``, which warns
    that a bare instance has no spec; made through ``gymnasium.make`` (the test above, where
    any warning is an error) there is none."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(NavigationEnv())
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1, messages
    assert "not having a spec" in messages[0]
    assert NavigationEnv.metadata["render_modes"] == []


@pytest.mark.parametrize(
    ("kwargs", "says"),
    [
        # a negative max_turn turned the robot right for a positive (left) action
        ({"max_turn": -90.0}, "max_turn: must be a finite number > 0"),
        ({"max_turn": float("nan")}, "max_turn: must be a finite number > 0"),
        # a NaN speed failed only at the first step; a negative one never moved the robot
        ({"speed": float("nan")}, "speed: must be a finite number > 0"),
        ({"speed": -0.06}, "speed: must be a finite number > 0"),
        ({"speed": "fast"}, "speed: must be a number"),
        # 0 gave the arena's limit, a negative limit truncated every episode after one step
        ({"max_steps": 0}, "max_steps: must be None (the arena's) or an integer >= 1"),
        ({"max_steps": -3}, "max_steps: must be None"),
        ({"max_steps": 2.5}, "max_steps: must be None"),
    ],
)
def test_nonsense_arguments_are_refused_naming_the_argument(
    kwargs: dict[str, object], says: str
) -> None:
    with pytest.raises(ValueError, match=re.escape(says)):
        NavigationEnv("empty", **kwargs)  # type: ignore[arg-type]


def test_a_positive_action_turns_left_and_max_steps_limits_the_episode() -> None:
    env = NavigationEnv("empty", max_turn=90.0, max_steps=2)
    env.reset(seed=0)
    _, _, _, truncated, info = env.step(np.array([1.0], dtype=np.float32))
    assert info["pose"].heading == pytest.approx(90.0)
    assert not truncated
    assert env.step(np.array([0.0], dtype=np.float32))[3]


def test_numpy_numbers_are_numbers() -> None:
    env = NavigationEnv(
        "empty", speed=np.float32(0.06), max_turn=np.float64(90), max_steps=np.int64(4)
    )
    assert (env.speed, env.max_turn, env.max_steps) == (pytest.approx(0.06), 90.0, 4)
