"""The config files: every value of every experiment, one base schema per experiment kind.

* :mod:`configs.base`: the training values every experiment shares (seed, model, optimizer,
  schedule, loss, logging);
* :mod:`configs.records`: ``python -m experiments.train`` on any records (``dnf_ce.py``,
  ``dnf_wce.py`` pick the loss);
* :mod:`configs.twentybn`: the 20BN runs (``20bn_ce.py``, ``20bn_wce.py``), the records
  schema with 20BN's frame size and ``predict``;
* ``gridworld.py``: ``python -m experiments.gridworld``;
* ``closed_loop.py``: ``python -m experiments.closed_loop``.

A command line loads its file with ``--config=FILE[:ARG]`` (``gp_jax.configs``), overrides
values one by one with ``--config.KEY=VALUE``, validates and locks the result: a key that is
not in the schema is a usage error naming the nearest valid one, a value out of its range
(``gp_jax.configs.schema``: the rule of every key of every kind) one naming the key, the
value and what is allowed. Group names mean one thing
everywhere: ``data`` is the input pipeline (workers, evaluation batch size, keyframe draws),
``input`` the frame size, ``data_dir`` the records folder. To add a setting, add it to its
kind's schema here (with its meaning in the docstring) and its rule to
``gp_jax.configs``' table; the experiment reads it from the config it is given.
"""
