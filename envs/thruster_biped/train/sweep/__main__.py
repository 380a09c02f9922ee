"""``python -m thruster_biped.train.sweep``: train/sweep.py's command."""

from thruster_biped.train.sweep.cli import main

main()
