#!/usr/bin/env bash
# The declared floors are true: every dependency at the lowest version pyproject.toml allows, in a venv of its
# own, runs the env and DRQN tests. torch stays at the Makefile's CPU pin: its floor from PyPI is a CUDA build.
#   bash .ci/lowest.sh [install | test]   (no argument: both; .ci/run installs while make test runs)
set -euo pipefail
cd "$(dirname "$0")/.."

VENV="${LOWEST_VENV:-.venv-lowest}"
PYTHON="${PYTHON:-python3}"
TORCH="$(sed -n 's/^TORCH ?= //p' Makefile)"
STEP="${1:-all}"

if [[ "$STEP" == install || "$STEP" == all ]]; then
    rm -rf "$VENV"
    "$PYTHON" -m venv "$VENV"
    "$VENV/bin/python" .ci/lowest_versions.py dev train > "$VENV/lowest.txt"
    echo "lowest.sh: $(paste -sd ' ' "$VENV/lowest.txt") $TORCH" >&2
    "$VENV/bin/pip" install --quiet --disable-pip-version-check --only-binary :all: "$TORCH" -r "$VENV/lowest.txt"
fi
if [[ "$STEP" == test || "$STEP" == all ]]; then
    # Here, not in install: an editable install writes into the source tree, as make setup's does.
    "$VENV/bin/pip" install --quiet --disable-pip-version-check --no-deps -e .
    "$VENV/bin/pytest" -p no:cacheprovider -n 2 --dist loadfile \
        tests/test_env_rules.py tests/test_env_observation.py tests/test_env_properties.py \
        tests/test_layout_and_config.py tests/test_vec_env.py tests/test_vector.py tests/test_variants.py \
        tests/test_wrappers.py tests/test_visits.py tests/test_drqn.py tests/test_buffers.py tests/test_policies.py \
        tests/test_drqn_model.py
fi
