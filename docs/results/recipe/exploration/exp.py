"""Experiment harness: train a preset with overrides, track validation vs wall time, evaluate held-out."""
import argparse, copy, json, os, sys, time
from pathlib import Path
import numpy as np
import torch as th
import yaml
from stable_baselines3.common.callbacks import BaseCallback
sys.path.insert(0, "/work/main")
from gh_harvest.algorithms import build_algorithm, run_wrapping
from gh_harvest.evaluation import evaluate
from gh_harvest.seeds import EVAL_SEED_START, VALIDATION_SEED_START
from gh_harvest.make import make_vec_env
from gh_harvest.run_config import load_preset, validate, with_defaults
from gh_harvest.overrides import set_path

class Tracker(BaseCallback):
    def __init__(self, every_s, n_val, env_kwargs, stop_goal, max_coll):
        super().__init__()
        self.every_s, self.n_val, self.env_kwargs = every_s, n_val, env_kwargs
        self.eval_s = 0.0; self.t0 = None; self.next = every_s; self.hist = []
        self.stop_goal, self.max_coll = stop_goal, max_coll
        self.best = None; self.best_w = None
    def _on_training_start(self):
        self.t0 = time.perf_counter()
    def train_s(self):
        return time.perf_counter() - self.t0 - self.eval_s
    def _on_step(self):
        if self.train_s() >= self.next:
            self.next += self.every_s
            s = time.perf_counter()
            r = evaluate(self.model, self.n_val, seed=VALIDATION_SEED_START, env_kwargs=self.env_kwargs).summary()
            self.eval_s += time.perf_counter() - s
            m = self.model
            pt = {"t": round(self.train_s(), 1), "ep": m._episode_num, "steps": m.num_timesteps, "eps": round(m.exploration_rate, 3),
                  "succ": r["success_rate"], "ret": round(r["mean_return"], 1), "coll": r["collisions_per_episode"], "eval_s": round(time.perf_counter()-s, 1)}
            self.hist.append(pt); print(json.dumps(pt), flush=True)
            ok = r["collisions_per_episode"] <= self.max_coll
            key = (ok, r["mean_return"])
            if self.best is None or key > self.best:
                self.best = key; self.best_w = copy.deepcopy(m.policy.state_dict()); self.best_pt = pt
            if self.stop_goal and ok and r["success_rate"] >= self.stop_goal and r["mean_return"] >= 700:
                return False
        return True

p = argparse.ArgumentParser()
p.add_argument("--preset", default="visits"); p.add_argument("--seed", type=int, default=0)
p.add_argument("--episodes", type=int, default=20000); p.add_argument("--n-envs", type=int, default=16)
p.add_argument("--set", action="append", default=[]); p.add_argument("--run", action="append", default=[])
p.add_argument("--every-s", type=float, default=30); p.add_argument("--n-val", type=int, default=200)
p.add_argument("--max-s", type=float, default=1e9); p.add_argument("--stop-goal", type=float, default=0)
p.add_argument("--max-coll", type=float, default=0.05); p.add_argument("--shaping", type=float, default=0); p.add_argument("--train-env", action="append", default=[])
p.add_argument("--out", required=True); p.add_argument("--profile", action="store_true")
a = p.parse_args()
th.set_num_threads(1)
preset = load_preset(a.preset)
cfg = with_defaults(copy.deepcopy(preset))
for item in a.set:
    k, _, v = item.partition("="); set_path(cfg["drqn"], k, yaml.safe_load(v))
for item in a.run:
    k, _, v = item.partition("="); set_path(cfg, k, yaml.safe_load(v))
cfg |= {"seed": a.seed, "episodes": a.episodes, "n_envs": a.n_envs, "algo": "drqn"}
validate(cfg)
env_kwargs = dict(cfg.get("env") or {})
if a.shaping:
    import gh_harvest.make as gm, shaping
    gm.HarvestVecEnv = lambda n, seed=None, **k: shaping.ShapedHarvestVecEnv(n, seed=seed, shaping_scale=a.shaping, **k)
train_kwargs = dict(env_kwargs)
for item in a.train_env:
    k, _, v = item.partition("="); train_kwargs[k] = yaml.safe_load(v)
env = make_vec_env(a.n_envs, seed=a.seed, env_kwargs=train_kwargs, **run_wrapping(cfg))
model = build_algorithm(cfg, env, a.seed)
tr = Tracker(a.every_s, a.n_val, env_kwargs, a.stop_goal, a.max_coll)
class TimeCap(BaseCallback):
    def _on_step(self): return tr.train_s() < a.max_s
t0 = time.perf_counter()
if a.profile:
    import cProfile, pstats
    pr = cProfile.Profile(); pr.enable()
model.learn((a.episodes + a.n_envs) * 200, callback=[tr, TimeCap()], total_episodes=a.episodes, log_interval=None)
if a.profile:
    pr.disable(); pstats.Stats(pr).sort_stats("cumulative").print_stats(45)
train_s = tr.train_s()
print(f"trained {model._episode_num} ep {model.num_timesteps} steps in {train_s:.1f}s")
res = {"args": vars(a), "train_s": train_s, "episodes": model._episode_num, "steps": model.num_timesteps, "hist": tr.hist}
last = evaluate(model, 1000, seed=EVAL_SEED_START, env_kwargs=env_kwargs).summary()
res["heldout_last"] = last
if tr.best_w is not None:
    model.policy.load_state_dict(tr.best_w)
    res["heldout_best"] = evaluate(model, 1000, seed=EVAL_SEED_START, env_kwargs=env_kwargs).summary(); res["best_pt"] = tr.best_pt
print(json.dumps({k: res.get(k) for k in ("heldout_last", "heldout_best", "best_pt")}))
Path(a.out).write_text(json.dumps(res, indent=1))
model.save(a.out.replace(".json", "-best.zip"))
