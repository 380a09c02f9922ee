"""``python train/sweep.py``: :mod:`thruster_biped.train.sweep.cli`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.sweep.cli import main

if __name__ == "__main__":
    main()
