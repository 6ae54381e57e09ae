"""Training rewards: the learner is paid otherwise, while the agent's view and every figure keep the task's."""

from __future__ import annotations

import numpy as np
import pytest
from cli_helpers import run_cli

from gh_harvest.layout import Layout
from gh_harvest.make import make_vec_env
from gh_harvest.training_rewards import VecTrainingRewards
from gh_harvest.vec_env import HarvestVecEnv

# The robot (B) starts on the base with an obstacle to its right and two fruits below it.
MAP = """
B#...
F....
F....
.....
.....
"""
SMALL = {"height": 5, "width": 5, "min_fruits": 2, "max_fruits": 2, "min_obstacles": 1, "max_obstacles": 1}
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def scripted(venv) -> list[float]:
    """Bump the obstacle, pick both fruits, go home: the rewards of each step."""
    harvest = venv.unwrapped
    harvest.set_options([{"layout": Layout.from_string(MAP)}])
    venv.reset()
    rewards = []
    for action in (RIGHT, DOWN, DOWN, UP, UP):
        _, reward, _, _ = venv.step(np.array([action]))
        rewards.append(float(reward[0]))
    return rewards


def test_each_event_is_paid_at_the_training_reward():
    task = scripted(HarvestVecEnv(1, seed=0, **SMALL))
    paid = scripted(VecTrainingRewards(HarvestVecEnv(1, seed=0, **SMALL), {"reward_collision": -1000.0,
                                                                         "reward_goal": 5000.0}))  # fmt: skip
    assert task == [-310.0, 240.0, 240.0, -10.0, 990.0]
    assert paid == [-1010.0, 240.0, 240.0, -10.0, 4990.0]


def test_the_agent_still_sees_the_tasks_previous_reward():
    plain = make_vec_env(1, seed=0, env_kwargs=SMALL, previous_action_reward=True)
    shaped = make_vec_env(1, seed=0, env_kwargs=SMALL, previous_action_reward=True,
                          training_rewards={"reward_collision": -1000.0})  # fmt: skip
    assert isinstance(shaped, VecTrainingRewards)
    for venv in (plain, shaped):
        venv.unwrapped.set_options([{"layout": Layout.from_string(MAP)}])
        venv.reset()
    (obs_plain, r_plain, _, _), (obs_shaped, r_shaped, _, _) = (v.step(np.array([RIGHT])) for v in (plain, shaped))
    np.testing.assert_array_equal(obs_plain, obs_shaped)
    assert obs_shaped[0, -1] == pytest.approx(-0.31)  # the task's -310, scaled: what the agent sees
    assert (r_plain[0], r_shaped[0]) == (-310.0, -1010.0)


def walk(venv, actions) -> list[float]:
    """The rewards of ``actions`` on MAP."""
    venv.unwrapped.set_options([{"layout": Layout.from_string(MAP)}])
    venv.reset()
    return [float(venv.step(np.array([action]))[1][0]) for action in actions]


def test_a_new_cell_is_paid_once_per_episode_while_the_robot_has_room():
    bonus = {"reward_new_cell": 8.0}
    # Down onto a fruit (new), back up to the base (stood on), down again (not new), down (fruit, new, now full),
    # then right (new, but full: no bonus).
    venv = VecTrainingRewards(HarvestVecEnv(1, seed=0, **SMALL), bonus)
    assert walk(venv, (DOWN, UP, DOWN, DOWN, RIGHT)) == [248.0, -10.0, -10.0, 240.0, -10.0]
    # A reset forgets the cells stood on; a collision moves nowhere new.
    assert walk(venv, (RIGHT, RIGHT, DOWN)) == [-310.0, -310.0, 248.0]


def test_an_unknown_reward_is_refused():
    with pytest.raises(ValueError, match="not rewards of a step"):
        VecTrainingRewards(HarvestVecEnv(1, seed=0), {"reward_bump": -1.0})


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("training_rewards=5", "must be a mapping"),
        ("training_rewards.reward_bump=-5", "unknown reward 'reward_bump'"),
        ("training_rewards.reward_collision=.inf", "must be a finite number"),
    ],
)
def test_a_bad_training_reward_is_refused_in_one_line(capsys, tmp_path, setting, message):
    code, _, err = run_cli(capsys, "train", "--run-dir", tmp_path / "run", "--preset", "paper", "--episodes", "4",
                           "--no-progress", "--set", setting)  # fmt: skip
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
