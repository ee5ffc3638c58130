"""The learners side by side on paired observations: the grid of learners (``mirl grid``).

For each observability, observation time and seed, L watches from S for that many steps
while it holds still (:func:`mirl_learn.learners.observations.watch_from_start`, the episode
seeded by the seed), and every method fits a model of the patrollers *from the same
observations* (paired), each once with the transition model the config tells L (``given``)
and once with L's estimate of it from the same sightings (``estimated``,
:func:`mirl_learn.learners.dynamics.estimated_model`, made once per observation window and
shared by the methods; its time is a column of its own and counted in ``total_s``). The
methods are fitted through the registry (``get_method(name).learn``), so a new learner
enters the grid by name. By default the seeds are the 100 from 2,000,000 on, held out: the
learners were tuned on other episodes (seeds from 0 in the tests and the diagnosis scripts,
``research/diagnose_objective.py`` and ``research/equilibrium_weights.py``; from 1,000,000
in ``research/react_threshold.py``; the sweeps' episodes come from hashed seeds through
:func:`mirl_learn.seeds.trial_seeds`). Every fit is scored against the world's true model
(whatever model L fitted with):

* ``agreement_<patroller>``, ``agreement_mean``: the share of all poses where the learned
  policy picks the true action (:func:`mirl_learn.learners.metrics.policy_agreement`);
  ``agreement_seen_*``: the same over the poses on the cells L sees (``Obs(S)``);
* ``lba_joint``: the learned behaviour accuracy, interaction states included
  (:func:`mirl_learn.learners.metrics.behaviour_accuracy`);
* ``eq_identified``, ``eq_entropy``: whether the most weighted candidate equilibrium is the
  true one and the entropy (nats) of the candidates' weights
  (:func:`mirl_learn.learners.metrics.equilibrium_identification`; empty for a method
  without candidates); ``interaction_seen``: whether L saw an interaction in its window;
* ``pred_<k>`` for k = 1, 5, 10, 20: prediction. At the end of the window L's belief is set
  up as the planner sets it up (a :class:`~mirl_learn.learners.projection.Tracker` of the
  learned model from each patroller's last sighting, conditioned on what L did not see
  until then), forecast 20 steps on; ``pred_k`` is the probability the forecast puts on
  the patrollers' true cells k steps after the window, averaged over the patrollers. The
  true future is the same seeded episode continued with L still holding still;
* ``fit_s`` (wall time of ``learn``), ``estimate_s`` (the noise estimate, ``estimated``
  only), ``total_s`` (their sum).

The modules, one job each: :mod:`~mirl_learn.experiments.grid.fits` (one observation
window's fits and their scores), :mod:`~mirl_learn.experiments.grid.table` (the table on
disk), :mod:`~mirl_learn.experiments.grid.run` (:func:`run_grid`: the methods, their
options, resumption, the processes), :mod:`~mirl_learn.experiments.grid.summary`
(:func:`summarise_grid`: tables, paired tests and the grid's aims) and
:mod:`~mirl_learn.experiments.grid.compare` (:func:`compare_grids`: two grids of the same
windows, paired).
"""

from __future__ import annotations

from typing import Any

from mirl_env.lazy import lazy_loader

#: Where each name lives, loaded on first use (PEP 562): the command line reads the
#: defaults (:mod:`.defaults`) without loading the learners the grid fits.
_EXPORTS = {
    "CSV_NAME": "mirl_learn.experiments.grid.table",
    "DEFAULT_CONFIG": "mirl_learn.experiments.grid.defaults",
    "DEFAULT_METHODS": "mirl_learn.experiments.grid.defaults",
    "DEFAULT_OBSERVABILITY": "mirl_learn.experiments.grid.defaults",
    "DEFAULT_SEEDS": "mirl_learn.experiments.grid.defaults",
    "DEFAULT_STEPS": "mirl_learn.experiments.grid.defaults",
    "DYNAMICS": "mirl_learn.experiments.grid.defaults",
    "FIRST_SEED": "mirl_learn.experiments.grid.defaults",
    "GridRequest": "mirl_learn.experiments.grid.run",
    "HORIZONS": "mirl_learn.experiments.grid.fits",
    "SIDECAR_NAME": "mirl_learn.experiments.grid.table",
    "START": "mirl_learn.experiments.grid.fits",
    "Settings": "mirl_learn.experiments.grid.fits",
    "Window": "mirl_learn.experiments.grid.fits",
    "choose_methods": "mirl_learn.experiments.grid.run",
    "columns": "mirl_learn.experiments.grid.fits",
    "compare_grids": "mirl_learn.experiments.grid.compare",
    "grid_rows": "mirl_learn.experiments.grid.table",
    "method_options": "mirl_learn.experiments.grid.run",
    "metric": "mirl_learn.experiments.grid.summary",
    "parse_options": "mirl_learn.experiments.grid.run",
    "pred_mean": "mirl_learn.experiments.grid.summary",
    "read_table": "mirl_learn.experiments.grid.table",
    "run_grid": "mirl_learn.experiments.grid.run",
    "summarise_grid": "mirl_learn.experiments.grid.summary",
    "true_future": "mirl_learn.experiments.grid.fits",
    "true_model": "mirl_learn.experiments.grid.fits",
}

__all__ = [
    "CSV_NAME",
    "DEFAULT_CONFIG",
    "DEFAULT_METHODS",
    "DEFAULT_OBSERVABILITY",
    "DEFAULT_SEEDS",
    "DEFAULT_STEPS",
    "DYNAMICS",
    "FIRST_SEED",
    "HORIZONS",
    "SIDECAR_NAME",
    "START",
    "GridRequest",
    "Settings",
    "Window",
    "choose_methods",
    "columns",
    "compare_grids",
    "grid_rows",
    "method_options",
    "metric",
    "parse_options",
    "pred_mean",
    "read_table",
    "run_grid",
    "summarise_grid",
    "true_future",
    "true_model",
]


_load = lazy_loader(__name__, _EXPORTS, globals())


def __getattr__(name: str) -> Any:
    return _load(name)
