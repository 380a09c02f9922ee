"""``python train/curves.py``: :mod:`thruster_biped.train.curves`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.curves import main

if __name__ == "__main__":
    main()
