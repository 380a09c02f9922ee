"""``python train/viewer.py``: :mod:`thruster_biped.train.viewer`'s command (its docstring and ``--help``
tell what it does)."""

from thruster_biped.train.viewer import main

if __name__ == "__main__":
    main()
