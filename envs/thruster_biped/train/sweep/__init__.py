"""Seeded sweeps of learned policies on Ray Tune (train/sweep.py), by job: the grid
(:mod:`~thruster_biped.train.sweep.grid`), one trial (:mod:`~thruster_biped.train.sweep.trial`),
the statistics (:mod:`~thruster_biped.train.sweep.statistics`), the tables and figure
(:mod:`~thruster_biped.train.sweep.report`), the Ray runner
(:mod:`~thruster_biped.train.sweep.ray_runner`) and the command line
(:mod:`~thruster_biped.train.sweep.cli`, whose docstring tells what a sweep does). Ray, rliable,
Stable-Baselines3 and matplotlib are imported where they are used. ``python -m
thruster_biped.train.sweep`` is train/sweep.py.
"""
