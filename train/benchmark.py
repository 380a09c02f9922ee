"""``python train/benchmark.py``: :mod:`thruster_biped.train.benchmark`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.benchmark import main

if __name__ == "__main__":
    main()
