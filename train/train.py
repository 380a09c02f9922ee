"""``python train/train.py``: :mod:`thruster_biped.train.training`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.training import main

if __name__ == "__main__":
    main()
