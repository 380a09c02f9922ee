"""``python train/distill.py``: :mod:`thruster_biped.train.distill`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.distill import main

if __name__ == "__main__":
    main()
