"""Optuna studies of DRQN's rewards, epsilon schedule and network against the paper's Table I (``gh-harvest tune``).

- ``space``: the search space file (``space.yaml``) and how its values enter a training config;
- ``base``: the base config (the paper preset under ``--config``) and a trial's model;
- ``objective``: a trial (train on K seeds, score on validation layouts, report, prune on divergence);
- ``study`` and ``storage``: creating or joining a study, journal file or database, dead workers;
- ``report``: ``best.yaml``, ``report.md`` and the plots; ``run``: one worker; ``cli``: the command.
"""
