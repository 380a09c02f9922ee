"""``python train/study.py``: :mod:`thruster_biped.train.study`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.study import main

if __name__ == "__main__":
    main()
