"""``python train/bundle.py``: :mod:`thruster_biped.train.bundle`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.bundle import main

if __name__ == "__main__":
    main()
