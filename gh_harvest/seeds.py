"""The seed ranges: training seeds, and the layouts of validation and evaluation, disjoint from them.

Training uses ``seed .. seed + n_envs - 1`` (and its continuations after a resume), small numbers; validation
plays ``reset(seed=VALIDATION_SEED_START + k)`` and the held-out evaluation ``reset(seed=EVAL_SEED_START + k)``.
"""

MAX_SEED = 2**32 - 1  # numpy's and SB3's seeding takes 32 bits
EVAL_SEED_START = 1_000_000
VALIDATION_SEED_START = 2_000_000  # snapshot choice and tuning's objective
