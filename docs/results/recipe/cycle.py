"""A batched step of the default recipe: acting alone, serial learning, the learner thread.

    python docs/results/recipe/cycle.py act|serial|thread [GIL switch interval, s]
"""
import sys, time, torch as th
from gh_harvest.run_config import resolve
from gh_harvest.algorithms import build_algorithm, run_wrapping
from gh_harvest.make import make_vec_env
th.set_num_threads(1)
mode = sys.argv[1]
if len(sys.argv) > 2: sys.setswitchinterval(float(sys.argv[2]))
config = resolve(None)
if mode == "act": config["drqn"]["learning_starts"] = 10**9
config["drqn"]["learner_thread"] = mode == "thread"
venv = make_vec_env(config["n_envs"], seed=0, env_kwargs=config["env"], **run_wrapping(config))
model = build_algorithm(config, venv, 0)
model.learn(total_timesteps=32*1000, total_episodes=10**6)
t = time.perf_counter(); n0 = model.num_timesteps
model.learn(total_timesteps=32*1500, total_episodes=10**6, reset_num_timesteps=False)
dt = time.perf_counter() - t; n = model.num_timesteps - n0
print(mode, "env steps/s", round(n/dt), "ms per 4-step cycle", round(dt/(n/128)*1e3, 2), "updates", model._n_updates)
