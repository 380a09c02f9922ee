"""``python train/distill_study.py``: :mod:`thruster_biped.train.distill_study`'s command (its docstring and
``--help`` tell what it does)."""

from thruster_biped.train.distill_study import main

if __name__ == "__main__":
    main()
