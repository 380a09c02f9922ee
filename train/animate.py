"""``python train/animate.py``: :mod:`thruster_biped.train.animate`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.animate import main

if __name__ == "__main__":
    main()
