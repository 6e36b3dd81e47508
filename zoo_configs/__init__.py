"""The rl-zoo style hyperparameter files ``{algo}.yml``, shipped inside the distribution.

A resource package (read with ``importlib.resources.files("zoo_configs")`` by
``sb3_br.zoo.config``) so that an installed ``sb3-br train`` finds them from any folder; a user's
own file (``--conf-file``) is read instead when given.
"""
