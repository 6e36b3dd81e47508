"""rl-zoo style tooling for teams: ``sb3-br train | enjoy | plot | reproduce`` (see :mod:`sb3_br.zoo.cli`).

Modules: ``cli`` (flags), ``config`` (YAML entries and envs), ``schema`` (validation and
``key:value`` parsing), ``exp_manager`` (training runs and their log layout), ``tuning`` and
``hyperparams_opt`` (Optuna), ``enjoy``, ``plots``, ``reproduce`` (Table 1 and Figure 3).
"""
