"""``python train/select_policy.py``: :mod:`thruster_biped.train.select_policy`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.select_policy import main

if __name__ == "__main__":
    main()
