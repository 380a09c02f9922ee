"""``python train/figures.py``: :mod:`thruster_biped.train.figures`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.figures import main

if __name__ == "__main__":
    main()
