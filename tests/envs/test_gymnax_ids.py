"""gymnax environments by id: ``jaxdqn.make("gymnax:<id>", ...)``, with gymnax's sticky
actions and constructor options, trained, saved and rebuilt like jaxdqn's own."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import jaxdqn  # before gymnax, which would start JAX's backend with one device
from jaxdqn.envs import record

pytest.importorskip("gymnax")


def test_minatar_with_the_full_action_set_and_sticky_actions():
    env, params = jaxdqn.make(
        "gymnax:Breakout-MinAtar", sticky_action_prob=0.1, use_minimal_action_set=False
    )
    assert env.num_actions == 6
    assert env.observation_space(params).shape == (10, 10, 4)
    obs, state = env.reset(jax.random.key(0), params)
    obs, state, reward, terminated, truncated, info = env.step(jax.random.key(1), state, 2, params)
    assert obs.shape == (10, 10, 4) and "final_observation" in info
    assert env.make_spec.options == {"use_minimal_action_set": False, "sticky_action_prob": 0.1}


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"sticky_action_prob": 1.5}, "sticky_action_prob=1.5"),
        ({"max_steps_in_episode": 100.5}, "max_steps_in_episode=100.5 must be an integer"),
        ({"no_such_option": 1}, "no_such_option=1 refused"),
    ],
)
def test_bad_options_are_refused_naming_them(overrides, message):
    with pytest.raises(ValueError, match=message):
        jaxdqn.make("gymnax:Breakout-MinAtar", **overrides)


def test_an_unknown_gymnax_id_names_the_nearest():
    with pytest.raises(ValueError, match="Did you mean Breakout-MinAtar"):
        jaxdqn.make("gymnax:Breakout-Minatar")


def test_a_gymnax_run_trains_and_its_environment_is_rebuilt_from_its_record():
    env_pair = jaxdqn.make("gymnax:CartPole-v1", max_steps_in_episode=50)
    config = jaxdqn.DQNConfig(
        total_timesteps=300, learning_starts=100, net_arch=(8,), seed_group_size=2
    )
    result = jaxdqn.train(config, env_pair, seeds=2, progress=False)
    assert np.isfinite(result.loss[:, -1]).all()
    environment, params = record.rebuild(result.env, result.env_params)
    assert int(params.max_steps_in_episode) == 50
    assert type(environment).__name__ == type(env_pair[0]).__name__
