"""Training, benchmarks, sweeps and the main job: the code of the commands in train/.

Each command of the repository's train/ folder is a thin entry point into a module here
(``python train/benchmark.py ...`` runs :func:`thruster_biped.train.benchmark.main`), so that
they import one another as an installed package, with no edit of ``sys.path``:

- :mod:`~thruster_biped.train.policy_spec`: policies named by a typed spec and the registry of
  the named baselines;
- :mod:`~thruster_biped.train.scenarios`: the evaluation and training conditions;
- :mod:`~thruster_biped.train.training` (train/train.py): training with Stable-Baselines3;
- :mod:`~thruster_biped.train.benchmark` (train/benchmark.py): policies on held-out seeds;
- :mod:`~thruster_biped.train.sweep` (train/sweep.py): seeded sweeps on Ray Tune;
- :mod:`~thruster_biped.train.select_policy`, :mod:`~thruster_biped.train.figures`,
  :mod:`~thruster_biped.train.viewer`, :mod:`~thruster_biped.train.animate`;
- :mod:`~thruster_biped.train.study` (train/study.py, the main job),
  :mod:`~thruster_biped.train.bundle` and :mod:`~thruster_biped.train.report` (results bundles
  and the tables and figures made from them).

``import thruster_biped`` imports none of this; the modules need the ``[train]`` extra
(Stable-Baselines3, matplotlib; the sweep ``[sweep]``: Ray Tune, rliable), imported where used.
"""
