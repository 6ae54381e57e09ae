#!/usr/bin/env bash
# What `pip install 'gh-harvest[deploy]'` gives a robot: a fresh venv with this checkout's deploy extra only, the
# packages pip resolved (neither torch nor stable_baselines3 may be among them), then an exported policy playing
# held-out episodes there through gh_harvest.deploy, and the command line's one-line refusal.
#
#   gh-harvest export --model models/drqn-visits.zip --out /tmp/policy.onnx
#   bash benchmarks/check_deploy_install.sh /tmp/policy.onnx [EXTRA_REQUIREMENTS, e.g. "onnxruntime==1.19.0 numpy==2.0.0"]
set -euo pipefail
policy=$(realpath "${1:?usage: check_deploy_install.sh POLICY.onnx [EXTRA_REQUIREMENTS]}")
root=$(cd "$(dirname "$0")/.." && pwd)
venv=$(mktemp -d)/venv
trap 'rm -rf "$(dirname "$venv")"' EXIT

echo "# command: bash benchmarks/check_deploy_install.sh $(printf "%q " "$@"); commit: $(git -C "$root" rev-parse HEAD)"
python3 -m venv "$venv"
# shellcheck disable=SC2086  # the extra requirements are several words on purpose
"$venv/bin/pip" install --quiet --disable-pip-version-check "$root[deploy]" ${2:-} > "$venv.log" 2>&1 ||
  { cat "$venv.log"; exit 1; }
echo "## pip list (python3 -m venv; pip install '.[deploy]' ${2:-})"
"$venv/bin/pip" list --disable-pip-version-check 2>/dev/null | tail -n +3
cd "$(dirname "$venv")"  # not the checkout: the installed package is the one imported
"$venv/bin/python" - "$policy" <<'EOF'
import importlib.util
import sys

import gymnasium as gym
import numpy as np

import gh_harvest
from gh_harvest.deploy import OnnxAgent

for package in ("torch", "stable_baselines3", "sb3_contrib"):
    assert importlib.util.find_spec(package) is None, f"{package} is installed"
print("## torch, stable_baselines3, sb3_contrib: not installed; gh_harvest from", gh_harvest.__file__)
agent = OnnxAgent(sys.argv[1])
env = gym.make("GreenhouseHarvest-v0")
successes, returns = 0, []
for k in range(100):
    observation, _ = env.reset(seed=1_000_000 + k)
    agent.reset()
    reward, total, done = 0.0, 0.0, False
    while not done:
        observation, reward, terminated, truncated, info = env.step(agent.act(observation, reward))
        total, done = total + reward, terminated or truncated
    successes += info["is_success"]
    returns.append(total)
print(f"## OnnxAgent on 100 episodes reset(seed=1_000_000 + k): success {successes} %, mean return {np.mean(returns):.1f}")
EOF
echo "## gh-harvest train without the train extra:"
"$venv/bin/gh-harvest" train 2>&1 && exit 1 || echo "(exit status $?)"
