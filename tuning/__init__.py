"""Optuna studies of the rewards DRQN is paid and its epsilon schedule against Table I (``gh-harvest tune``).

- ``space``: the search space file (``space.yaml``) and how its values enter a training config;
- ``base``: the base config (the default recipe under ``--config``), Table I's trial on it, a trial's model;
- ``objective``: a trial (train on K seeds, score on validation layouts, report, prune on divergence);
- ``study`` and ``storage``: creating or joining a study, journal file or database, dead workers;
- ``report``: ``best.yaml``, ``report.md`` and the plots; ``run``: one worker; ``cli``: the command.
"""
