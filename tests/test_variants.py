"""The paper's future work as variants (Section IV): static greenhouses, ripening, several fruits, rows.

Each variant is ``GreenhouseHarvest-v0`` under config fields, so the tests pin each new rule on
text maps as the base env's tests do, check the registered variants with both env checkers, and
run the batched env in lockstep with single envs.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import DOWN, LEFT, RIGHT, robot_cell
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gh_harvest
from gh_harvest import VARIANTS, ConfigError, HarvestConfig, HarvestEnv, Layout, LayoutError
from gh_harvest.actions import PICK
from gh_harvest.layout import NAMED_LAYOUTS, plant_rows
from gh_harvest.random_layouts import random_layout
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.world import OBSTACLE, counter_uniforms

GREEN, WHITE = (0, 255, 0), (255, 255, 255)

# Every variant's settings at once: they are independent fields of one config.
ALL_AT_ONCE = {
    **VARIANTS["GreenhouseHarvest-Rows-v0"],
    **VARIANTS["GreenhouseHarvest-Ripening-v0"],
    **VARIANTS["GreenhouseHarvest-MultiFruit-v0"],
    "persistent": True,
    "regrow_steps": 10,
}
SETTINGS = {**VARIANTS, "all-at-once": ALL_AT_ONCE}


def centre(obs: np.ndarray) -> tuple[int, ...]:
    return tuple(int(v) for v in obs[1, 1])


def east(obs: np.ndarray) -> tuple[int, ...]:
    return tuple(int(v) for v in obs[1, 2])


# --- registration and checkers ---------------------------------------------------------------


def test_the_four_variants_are_registered_as_the_same_env_under_config_fields():
    assert set(VARIANTS) == {
        "GreenhouseHarvest-Static-v0",
        "GreenhouseHarvest-Ripening-v0",
        "GreenhouseHarvest-MultiFruit-v0",
        "GreenhouseHarvest-Rows-v0",
    }
    for env_id, kwargs in VARIANTS.items():
        spec = gym.spec(env_id)
        assert spec.entry_point == gym.spec("GreenhouseHarvest-v0").entry_point
        assert spec.kwargs == kwargs
        env = gym.make(env_id).unwrapped
        assert env.config == HarvestConfig.from_kwargs(**kwargs)


@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_each_variant_passes_both_env_checkers_without_warnings(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("GreenhouseHarvest-v0", **SETTINGS[name]).unwrapped)
        # SB3 only notes that its default CnnPolicy wants images of at least 36x36; ours is a 3x3 window.
        warnings.filterwarnings("ignore", message="The minimal resolution for an image")
        sb3_check_env(gym.make("GreenhouseHarvest-v0", **SETTINGS[name]).unwrapped)


@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_each_variant_batches_in_lockstep_with_single_envs(name):
    # Short episodes so that every env resets several times (a persistent greenhouse carries over).
    kwargs = {**SETTINGS[name], "max_steps": 40}
    n_envs, seed = 3, 5
    vec = HarvestVecEnv(n_envs, seed=seed, **kwargs)
    singles = [HarvestEnv(**kwargs) for _ in range(n_envs)]
    vec_obs = vec.reset()
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(vec_obs[i], env.reset(seed=seed + i)[0])
    rng = np.random.default_rng(seed)
    episodes = 0
    for _ in range(300):
        actions = rng.integers(0, vec.action_space.n, n_envs)
        vec_obs, vec_rewards, vec_dones, vec_infos = vec.step(actions)
        for i, env in enumerate(singles):
            obs, reward, terminated, truncated, info = env.step(int(actions[i]))
            assert vec_rewards[i] == reward and vec_dones[i] == (terminated or truncated)
            if terminated or truncated:
                episodes += 1
                np.testing.assert_array_equal(vec_infos[i]["terminal_observation"], obs)
                assert {key: vec_infos[i][key] for key in info} == info
                obs, _ = env.reset()
            np.testing.assert_array_equal(vec_obs[i], obs)
            assert vec.world.layout(i) == env.layout
    assert episodes >= 3 * n_envs


@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_each_variant_keeps_the_invariants_on_every_step(name):
    # Fruit is conserved (on the field + collected = present at the start + regrown), the robot never
    # stands on an obstacle, and each reward is the sum of its events.
    config = HarvestConfig(**{**SETTINGS[name], "max_steps": 50})
    env = HarvestEnv(**config.to_dict())
    rng = np.random.default_rng(1)
    env.reset(seed=1)
    load = collisions = 0
    for _ in range(400):
        _, reward, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        assert env.world.fruit_grid(0).sum() + info["fruits_collected"] == info["fruits_total"]
        assert env.world.grid(0)[robot_cell(env)] != OBSTACLE
        picked, collided = info["load"] - load, info["collisions"] - collisions
        events = config.reward_collision * collided + config.reward_fruit * picked + config.reward_goal * terminated
        assert reward == config.reward_move + events
        load, collisions = info["load"], info["collisions"]
        if terminated or truncated:
            env.reset()
            load = collisions = 0


@pytest.mark.parametrize("env_id", sorted(VARIANTS))
def test_each_variant_renders_and_works_through_make_vec(env_id):
    env = gym.make(env_id, render_mode="rgb_array").unwrapped
    env.reset(seed=0)
    height, width = env.layout.shape
    assert env.render().shape == (24 * height, 24 * width, 3)
    vector = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    obs, _ = vector.reset(seed=0)
    assert obs.shape == (2, 3, 3, 3)
    vector.step(np.zeros(2, dtype=np.int64))


# --- Static: a fixed greenhouse that carries over, plants that regrow -------------------------

STATIC = {"layout": "BF.F\n....", "capacity": 1, "min_fruits": 1, "persistent": True, "regrow_steps": 3}


def test_a_persistent_greenhouse_keeps_its_uncollected_fruit_into_the_next_episode():
    env = HarvestEnv(**STATIC)
    env.reset(seed=0)
    env.step(RIGHT)  # picks (0, 1)
    *_, terminated, _, info = env.step(LEFT)
    assert terminated and info["is_success"]
    _, info = env.reset()
    assert robot_cell(env) == (0, 0) and info["load"] == 0 and info["steps"] == 0
    assert env.layout.to_string() == "B..F\n...."  # the picked plant is still bare, the other still bears
    assert info["fruits_total"] == 1


def test_a_picked_plant_bears_again_after_regrow_steps_even_across_episodes():
    env = HarvestEnv(**STATIC)
    env.reset(seed=0)
    env.step(RIGHT)  # step 1: (0, 1) picked, 3 steps to regrow
    env.step(LEFT)  # step 2: delivered
    _, info = env.reset()
    env.step(DOWN)  # step 3
    assert env.layout.to_string()[1] == "."
    _, _, _, _, info = env.step(RIGHT)  # step 4: 3 steps after the pick
    assert env.layout.to_string() == "BF.F\n...."
    assert info["fruits_total"] == 2  # the fruit there at the start plus the regrown one


def test_a_seeded_reset_starts_a_persistent_greenhouse_afresh():
    env = HarvestEnv(**STATIC)
    env.reset(seed=0)
    env.step(RIGHT)
    env.reset(seed=0)
    assert env.layout.to_string() == "BF.F\n...."


def test_a_plant_regrows_within_an_episode_and_alone_can_fill_the_robot():
    env = HarvestEnv(layout="BF.", regrow_steps=2)
    env.reset(seed=0)
    # Picked at step 1, bare while the robot comes back at step 3, bearing again after that step.
    rewards = [env.step(a)[1] for a in (RIGHT, RIGHT, LEFT, RIGHT, LEFT)]
    assert rewards == [240.0, -10.0, -10.0, -10.0, 240.0]
    _, reward, terminated, _, info = env.step(LEFT)
    assert terminated and reward == 990.0 and info["fruits_total"] == 2 and info["fruits_collected"] == 2


def test_the_static_variant_plays_its_named_greenhouse_from_a_staggered_start():
    named = Layout.from_string(NAMED_LAYOUTS["greenhouse-10x10"])
    env = gym.make("GreenhouseHarvest-Static-v0").unwrapped
    bearing = []
    for seed in range(20):
        env.reset(seed=seed)
        layout, timers = env.layout, env.world._field(env.world.regrow_timer, 0)
        assert np.array_equal(layout.obstacles, named.obstacles) and layout.base == named.base
        # Each of the map's plants either bears or regrows (1..100 steps to go); nowhere else is fruit.
        assert np.array_equal((layout.fruit > 0) | (timers > 0), named.fruit > 0)
        assert not (layout.fruit > 0)[timers > 0].any() and timers.max() <= 100
        bearing.append(layout.n_fruits)
    assert 3 <= np.mean(bearing) <= 9 and len(set(bearing)) > 3  # about half of 12, varying by seed
    env.reset(seed=0)
    first = env.layout
    env.reset(seed=0)
    assert env.layout == first


def test_a_layout_can_be_a_map_file_and_the_config_records_its_text(tmp_path):
    path = tmp_path / "house.txt"
    path.write_text("BF\nF#\n")
    config = HarvestConfig(layout=str(path))
    assert Layout.from_string(config.layout).to_string() == "BF\nF#"


# --- Ripening: only ripe fruit can be picked ----------------------------------------------------


def test_unripe_fruit_cannot_be_picked_and_the_robot_walks_through_it():
    env = HarvestEnv(layout="BfF", ripeness_levels=2, ripen_prob=0.0, capacity=1, min_fruits=1)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(RIGHT)
    assert reward == -10.0 and info["load"] == 0 and robot_cell(env) == (0, 1)
    _, reward, _, _, info = env.step(RIGHT)
    assert reward == -10.0 + 250.0 and info["load"] == 1


def test_fruit_ripens_one_stage_per_step_with_certainty_at_ripen_prob_1():
    env = HarvestEnv(layout="B.f", ripeness_levels=2, ripen_prob=1.0, capacity=1, min_fruits=1)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(RIGHT)
    assert east(obs) == GREEN and env.layout.to_string() == "B.F"
    _, reward, *_ = env.step(RIGHT)
    assert reward == -10.0 + 250.0


def test_ripeness_is_a_colour_scale_from_pale_to_green():
    env = HarvestEnv(ripeness_levels=4)  # the colours are read at the reset, before any fruit can ripen
    layout = Layout.from_string("B...")
    stages = np.array([[0, 3, 2, 1]], dtype=np.uint8)
    env.reset(seed=0, options={"layout": Layout(layout.obstacles, np.array([[0, 1, 1, 1]]), (0, 0), stages)})
    pixels = [tuple(int(v) for v in p) for p in env.world.field_colours(0)[0]]
    assert pixels[1:] == [(191, 255, 191), (128, 255, 128), (64, 255, 64)]
    assert len(set(pixels[1:]) | {WHITE, GREEN}) == 5


def test_ripening_draws_match_ripen_prob_and_do_not_depend_on_the_batch():
    key = np.full(20_000, 12345, dtype=np.uint64)
    cells = np.arange(20_000)
    draws = counter_uniforms(key, np.full(20_000, 7), cells)
    assert draws.min() >= 0.0 and draws.max() < 1.0
    assert np.histogram(draws, bins=10, range=(0, 1))[0].min() > 1800  # ~2000 per bin
    np.testing.assert_array_equal(counter_uniforms(key[:5], np.full(5, 7), cells[:5]), draws[:5])
    assert not np.array_equal(counter_uniforms(key, np.full(20_000, 8), cells), draws)
    # In a world of many greenhouses, one stage at chance 0.1 ripens about a tenth of the fruit per step.
    vec = HarvestVecEnv(500, seed=0, layout="Bf", capacity=1, min_fruits=1, ripeness_levels=2, ripen_prob=0.1)
    vec.reset()
    vec.step(np.full(500, 0))  # everyone bumps into the top wall
    ripe = sum(vec.world.layout(i).unripe.sum() == 0 for i in range(500))
    assert 30 <= ripe <= 70


def test_random_layouts_without_ripening_have_enough_ripe_fruit():
    # ripen_prob 0 leaves unripe fruit unripe for good: a random greenhouse needs capacity ripe fruits.
    config = HarvestConfig(min_fruits=2, max_fruits=2, ripeness_levels=4, ripen_prob=0.0)
    rng = np.random.default_rng(0)
    for _ in range(100):
        layout = random_layout(config, rng)
        assert layout.fruit[layout.reachable() & (layout.unripe == 0)].sum() >= config.capacity


def test_random_layouts_give_up_on_a_config_that_almost_never_has_enough_ripe_fruit():
    config = HarvestConfig(capacity=20, min_fruits=20, max_fruits=20, ripeness_levels=2, ripen_prob=0.0)
    with pytest.raises(LayoutError, match="no greenhouse in 10,000 draws had 20 ripe fruits"):
        random_layout(config, np.random.default_rng(0))  # each draw has 20 ripe fruits with chance 2**-20


def test_random_ripening_layouts_start_at_every_stage():
    config = HarvestConfig(**VARIANTS["GreenhouseHarvest-Ripening-v0"])
    rng = np.random.default_rng(0)
    stages = np.concatenate([(lay := random_layout(config, rng)).unripe[lay.fruit > 0] for _ in range(30)])
    assert set(stages.tolist()) == {0, 1, 2, 3}


# --- MultiFruit: k fruits per plant, capacity w, an explicit pick --------------------------------

MULTI = {"fruits_per_plant": 3, "capacity": 4, "pick_action": True, "min_fruits": 2}


def test_with_the_pick_action_entering_a_plant_takes_nothing_and_each_pick_takes_one():
    env = HarvestEnv(**MULTI)
    assert env.action_space == gym.spaces.Discrete(5)
    env.reset(seed=0, options={"layout": "B32"})
    _, reward, _, _, info = env.step(RIGHT)
    assert reward == -10.0 and info["load"] == 0
    rewards = [env.step(PICK)[1] for _ in range(3)]
    assert rewards == [240.0, 240.0, 240.0] and env.layout.to_string() == "B.2"
    _, reward, _, _, info = env.step(PICK)  # the plant is bare now: a wasted step
    assert reward == -10.0 and info["load"] == 3
    env.step(RIGHT)
    assert env.step(PICK)[1] == 240.0
    _, reward, _, _, info = env.step(PICK)  # full: the last fruit stays
    assert reward == -10.0 and info["load"] == 4 and env.layout.to_string() == "B.F"
    env.step(LEFT)
    _, reward, terminated, _, info = env.step(LEFT)
    assert terminated and reward == -10.0 + 1000.0 and info["fruits_collected"] == 4


def test_the_robot_pixel_shows_the_ripe_fruit_under_it_and_its_load():
    env = HarvestEnv(**MULTI)
    env.reset(seed=0, options={"layout": "B3F"})
    obs, *_ = env.step(RIGHT)
    assert centre(obs) == (128, 0, 255)
    obs, *_ = env.step(PICK)
    assert centre(obs) == (85, 0, 191)
    assert tuple(int(v) for v in env.world.field_colours(0)[0, 1]) == (0, 212, 0)  # 2 of 3 fruits: darker
    for _ in range(2):
        obs, *_ = env.step(PICK)
    assert centre(obs) == (0, 0, 64)  # the plant is bare, the load 3 of 4


def test_without_the_pick_action_several_fruits_are_taken_one_per_entry():
    env = HarvestEnv(fruits_per_plant=2, min_fruits=1)
    env.reset(seed=0, options={"layout": "B2."})
    assert env.step(RIGHT)[1] == 240.0
    env.step(RIGHT)
    _, reward, _, _, info = env.step(LEFT)
    assert reward == 240.0 and info["load"] == 2


def test_random_multifruit_layouts_have_k_fruits_per_plant():
    config = HarvestConfig(**VARIANTS["GreenhouseHarvest-MultiFruit-v0"])
    layout = random_layout(config, np.random.default_rng(0))
    assert set(np.unique(layout.fruit).tolist()) == {0, 3}


# --- Rows: a pipe-rail greenhouse ---------------------------------------------------------------


def test_rows_layouts_have_plant_rows_aisles_a_headland_and_the_base_at_its_end():
    config = HarvestConfig(**VARIANTS["GreenhouseHarvest-Rows-v0"])
    rows = plant_rows(20, 40)
    rng = np.random.default_rng(0)
    for _ in range(5):
        layout = random_layout(config, rng)
        assert layout.shape == (20, 40) and layout.base == (19, 0)
        assert layout.obstacles[rows].all() and not layout.obstacles[:, 0].any()  # rows block, the path is open
        assert not layout.fruit[rows].any() and not layout.fruit[:, 0].any()  # fruit hangs in the aisles
        assert 10 <= layout.n_fruits <= 40 and 0 <= (layout.obstacles & ~rows).sum() <= 10
        assert layout.fruit[layout.reachable()].sum() >= config.capacity
    # Each aisle is open only at the headland: from (0, 5) the robot cannot go down except along the aisle.
    assert rows[1, 1:].all() and not rows[0].any() and not rows[:, 0].any()


def test_the_rows_variant_plays_a_20x40_field():
    env = gym.make("GreenhouseHarvest-Rows-v0").unwrapped
    obs, _ = env.reset(seed=3)
    assert env.world.height == 20 and env.world.width == 40 and robot_cell(env) == (19, 0)
    assert tuple(int(v) for v in obs[1, 2]) == (255, 0, 0)  # the first plant row, east of the base


# --- config -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"persistent": True}, "regrow_steps=0 runs out of fruit"),
        ({"persistent": 1, "regrow_steps": 5}, "persistent must be true or false"),
        ({"regrow_steps": -1}, "regrow_steps must be between 0 and"),
        ({"staggered": True}, "a staggered greenhouse needs plants that regrow"),
        ({"ripeness_levels": 0}, "ripeness_levels must be between 1 and 16"),
        ({"ripen_prob": 1.5}, "ripen_prob must be a probability"),
        ({"fruits_per_plant": 10}, "fruits_per_plant must be between 1 and 9"),
        ({"fruits_per_plant": 3, "capacity": 7, "min_fruits": 2}, r"min_fruits must be between 3 .*capacity / k"),
        ({"layout_kind": "maze"}, "layout_kind must be one of random, rows"),
        ({"layout_kind": "rows", "height": 4, "width": 5}, "does not fit in the 8 aisle cells"),
        ({"layout": "no-such-greenhouse"}, "neither a named layout .*greenhouse-10x10.* nor an existing map file"),
        ({"layout": "B.#F"}, r"0 fruit\(s\) reachable from the base, fewer than 2 \(capacity=2"),
        ({"layout": "BfF"}, "unripe fruit 'f' but ripeness_levels is 1"),
        # Fruit that never ripens can never be picked, so it does not count toward ending an episode.
        ({"layout": "BfF", "ripeness_levels": 2, "ripen_prob": 0.0}, r"1 fruit\(s\) reachable .*that can ripen"),
        ({"layout": "Bff", "ripeness_levels": 2, "ripen_prob": 0.0, "regrow_steps": 5}, "0 fruit.* fewer than 2"),
        # Regrown fruit starts unripe and, at ripen_prob 0, stays so: one ripe plant cannot fill the robot.
        ({"layout": "BF..", "ripeness_levels": 2, "ripen_prob": 0.0, "regrow_steps": 1}, "1 fruit.* fewer than 2"),
        ({"layout": "B3F"}, "a plant with 3 fruits, more than fruits_per_plant=1"),
        ({"layout": "B.x"}, "as a map text: the map has unknown character"),
        ({"layout": "B.\nx."}, "layout: the map has unknown character"),
        ({"pick_action": "yes"}, "pick_action must be true or false"),
    ],
)
def test_variant_settings_are_validated_with_clear_errors(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        gym.make("GreenhouseHarvest-v0", **kwargs)


def test_text_maps_write_fruit_counts_and_unripe_fruit():
    layout = Layout.from_string("B3f\n.F#")
    assert layout.fruit.tolist() == [[0, 3, 1], [0, 1, 0]] and layout.unripe.tolist() == [[0, 0, 1], [0, 0, 0]]
    assert layout.to_string() == "B3f\n.F#" and Layout.from_string(layout.to_string()) == layout
    assert gh_harvest.HarvestConfig().layout is None


# --- planners -----------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", sorted(VARIANTS))
def test_the_planners_harvest_every_variant(env_id):
    from gh_harvest.evaluation import evaluate
    from gh_harvest.planners import make_planner

    kwargs = VARIANTS[env_id]
    config = HarvestConfig(**kwargs)
    frontier = evaluate(make_planner("frontier", config), 8, env_kwargs=kwargs)
    oracle = evaluate(make_planner("oracle", config), 8, env_kwargs=kwargs)
    random = evaluate(make_planner("random", config, seed=0), 8, env_kwargs=kwargs)
    assert frontier.success_rate == oracle.success_rate == 1.0
    assert frontier.collisions_per_episode == oracle.collisions_per_episode == 0
    assert oracle.mean_return >= frontier.mean_return > random.mean_return


def test_the_frontier_planner_picks_as_much_as_fits_with_the_pick_action():
    from gh_harvest.planners import FrontierPlanner

    env = HarvestEnv(**MULTI)
    obs, _ = env.reset(seed=0, options={"layout": "B3..\n...F"})  # the single fruit is out of sight
    planner, state, start, actions = FrontierPlanner(env.config), None, np.ones(1, dtype=bool), []
    for _ in range(20):
        action, state = planner.predict(obs[None], state, start)
        start[:] = False
        actions.append(int(action[0]))
        obs, _, terminated, _, info = env.step(int(action[0]))
        if terminated or info["fruits_collected"] == 3:
            break
    assert actions[:4] == [RIGHT, PICK, PICK, PICK] and env.layout.to_string() == "B...\n...F"


# --- the command line ---------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", sorted(VARIANTS))
def test_train_with_env_id_keeps_the_variants_settings(env_id):
    from gh_harvest.run_config import resolve

    env = resolve(overrides={"env_id": env_id})["env"]
    assert {key: env.get(key) for key in VARIANTS[env_id]} == VARIANTS[env_id]
