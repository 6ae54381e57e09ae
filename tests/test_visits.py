"""``VecVisitTargets``: where the robot has stood, tracked from its own view and moves, exactly as the world has it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from gh_harvest.make import make_vec_env
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.visits import HOME_TARGETS, VISIT_TARGETS, VecVisitTargets
from gh_harvest.wrappers import VecPreviousActionReward

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def with_targets(venv: HarvestVecEnv, home_direction: bool = False) -> VecVisitTargets:
    return VecVisitTargets(venv, (venv.world.height, venv.world.width), home_direction=home_direction)


def test_targets_follow_the_path_count_a_failed_move_as_staying_and_leave_the_episode_unchanged():
    layout = "....F\n.B...\n....F"
    actions = [RIGHT, LEFT, UP, DOWN, DOWN, DOWN, LEFT]  # the third down heads off the field: a collision
    plain, visiting = HarvestVecEnv(1, seed=0, layout=layout), with_targets(HarvestVecEnv(1, seed=0, layout=layout))
    np.testing.assert_array_equal(plain.reset(), visiting.reset())
    targets, rewards = [], []
    for action in actions:
        a, b = plain.step(np.array([action])), visiting.step(np.array([action]))
        for without, with_ in zip(a[:3], b[:3], strict=True):  # observations, rewards, dones: all the same
            np.testing.assert_array_equal(without, with_)
        assert "auxiliary_target" not in a[3][0]
        targets.append(b[3][0]["auxiliary_target"].tolist())
        rewards.append(float(b[1][0]))
    assert rewards[5] == -310.0, "the sixth move collides"
    # Each step's target belongs to the observation acted on: (up, down, left, right, own cell) stood on before.
    assert targets == [
        [0, 0, 0, 0, 0],  # at the base, at the start: nowhere yet
        [0, 0, 1, 0, 0],  # right of the base: the base is to its left
        [0, 0, 0, 1, 1],  # back on the base: stood there, and on the cell to its right
        [0, 1, 0, 0, 0],  # above the base
        [1, 0, 0, 1, 1],  # the base again: the cells above it and right of it were stood on
        [1, 0, 0, 0, 0],  # below the base, at the field's edge: heads off it and stays
        [1, 0, 0, 0, 1],  # still there, so it has now stood on its own cell
    ]
    visiting.reset()  # a new episode forgets the old path
    assert visiting.step(np.array([UP]))[3][0]["auxiliary_target"].tolist() == [0, 0, 0, 0, 0]


def test_home_targets_say_where_the_base_lies_after_the_visit_targets():
    homing = with_targets(HarvestVecEnv(1, seed=0, layout="....F\n.B...\n....F"), home_direction=True)
    homing.reset()
    targets = [homing.step(np.array([action]))[3][0]["auxiliary_target"] for action in [RIGHT, RIGHT, UP, DOWN, DOWN]]
    assert homing.n_targets == VISIT_TARGETS + HOME_TARGETS and targets[0].shape == (9,)
    # Whether the base lies above, below, left or right of the robot, at the observation acted on.
    assert [t[VISIT_TARGETS:].tolist() for t in targets] == [
        [0, 0, 0, 0],  # on the base
        [0, 0, 1, 0],  # one right of it
        [0, 0, 1, 0],  # two right
        [0, 1, 1, 0],  # above and right of it: the base is below, to the left
        [0, 0, 1, 0],  # back in its row
    ]


@pytest.mark.parametrize("env_id", [name for name in gym.registry if name.startswith("GreenhouseHarvest")])
def test_targets_equal_the_worlds_own_record_of_the_path_on_random_play(env_id):
    """The dead reckoning against the truth: the world's positions, over collisions, pick actions and autoresets."""
    venv = HarvestVecEnv(8, seed=3, **gym.spec(env_id).kwargs)
    visiting = with_targets(venv, home_direction=True)
    world = venv.world
    neighbours = np.append(world.move_offsets[:4], 0)  # up, down, left, right, own: in the padded flat layout
    stood: list[set[int]] = [set() for _ in range(venv.num_envs)]
    visiting.reset()
    rng = np.random.default_rng(0)
    episodes = collisions = ones = 0
    for _ in range(1500):
        here = world.position.copy()
        stood_near = [[cell in stood[i] for cell in here[i] + neighbours] for i in range(venv.num_envs)]
        rows, columns = np.divmod(here, world.padded_width)
        base_rows, base_columns = np.divmod(world.base, world.padded_width)
        home = np.stack([rows > base_rows, rows < base_rows, columns > base_columns, columns < base_columns], axis=1)
        expected = np.concatenate([np.array(stood_near, dtype=bool).reshape(-1, VISIT_TARGETS), home], axis=1)
        collided_before = world.collisions.copy()
        _, _, dones, infos = visiting.step(rng.integers(venv.action_space.n, size=venv.num_envs))
        got = np.array([info["auxiliary_target"] for info in infos])
        np.testing.assert_array_equal(got, expected.astype(np.float32))
        collisions += int(np.sum((world.collisions > collided_before) & ~dones))  # failed moves (autoreset zeroes)
        ones += int(got[:, :VISIT_TARGETS].sum())
        for i in range(venv.num_envs):
            stood[i] = set() if dones[i] else stood[i] | {int(here[i])}
        episodes += int(dones.sum())
    assert episodes >= 5 and collisions > 100 and 0 < ones < 1500 * venv.num_envs * VISIT_TARGETS


def test_targets_need_the_raw_colour_windows():
    with pytest.raises(ValueError, match="raw colour windows"):
        VecVisitTargets(VecPreviousActionReward(HarvestVecEnv(2, seed=0)), (10, 10))


def test_make_vec_env_tracks_the_raw_windows_under_the_previous_action_and_reward():
    venv = make_vec_env(2, seed=0, previous_action_reward=True, visit_targets=True)
    obs = venv.reset()
    assert obs.shape == (2, 27 + 5)  # the augmented vectors reach the agent
    _, _, _, infos = venv.step(np.array([UP, DOWN]))
    assert all(info["auxiliary_target"].shape == (VISIT_TARGETS,) for info in infos)
    plain = make_vec_env(2, seed=0)
    plain.reset()
    assert "auxiliary_target" not in plain.step(np.array([UP, DOWN]))[3][0]


@pytest.mark.parametrize("actions", [np.array([0.7, 3.9]), np.array([-1, 2])], ids=["floats", "out of range"])
def test_refused_actions_leave_the_dead_reckoning_where_it_was(actions):
    targets = VecVisitTargets(HarvestVecEnv(2, seed=0), (10, 10))
    targets.reset()
    before = targets._position.copy()
    with pytest.raises(ValueError, match="action"):
        targets.step_async(actions)
    assert np.array_equal(targets._position, before)


def test_the_wrong_number_of_actions_is_refused_in_the_envs_words_under_the_wrappers():
    for venv in (
        VecPreviousActionReward(HarvestVecEnv(2, seed=0)),
        VecVisitTargets(HarvestVecEnv(2, seed=0), (10, 10)),
    ):
        venv.reset()
        with pytest.raises(ValueError, match=r"expected 2 action\(s\), one per env"):
            venv.step_async(np.array([1]))
