r"""``slipwalk tune``: the predictor's margins and the reactions tuned with Optuna.

The package: the study's parts (:mod:`.spec`), the objectives and the choice
(:mod:`.objectives`), a trial's configuration and walks (:mod:`.trials`), the Optuna study and
its workers (:mod:`.study`), the outputs (:mod:`.exports`) and the entry point (:mod:`.run`).

A trial sets the tuned keys (:mod:`slipwalk.tune_config`: the search space) on top of each
tuning course (a scenario, ``configs/scenarios/NAME.toml``, optionally at a mu:
``NAME:MU``) in ``reactions.mode = "slip_aware"`` (unless ``--set`` says otherwise) and walks
every (course, seed) pair. Each walk is seeded as a ``slipwalk course`` run (``run.seed``
and, in a patchwork course, the floor's layout), so that a trial's result depends only on
its values: a trial can be rerun and gives the same figures.

Objectives (over the trial's walks, the walks of every course and seed pooled)
    1. ``falls`` (minimize): the share of walks that fell, in [0, 1];
    2. ``slip_distance_m`` (minimize): the mean slip distance of a walk (m), the summed
       sliding of the stance feet (:mod:`slipwalk.metrics`);
    3. ``speed_mps`` (maximize): the mean course speed (m/s): on a course with a finish line
       (``run.goal_distance`` > 0), goal / ``time_to_goal_s`` for a walk that crossed it, and
       ``distance_m`` / the time limit (``run.duration``) for a walk that did not (it fell or
       stopped: it is charged the whole time limit); without a finish line the walk's
       ``walking_speed_mps``.

Constraint
    The mean ``false_alarms_per_step`` of the trial's walks (flag runs of the predictor with
    no slip, per step) <= ``tune.false_alarms_limit`` (default 0.5, ``--false-alarms-limit``):
    ``constraints_func`` returns ``(mean - limit,)``, feasible when <= 0, so that the sampler
    (TPE or NSGA-II with constraints) prefers feasible trials. (The untuned slip-aware
    walker measured 1.1 false alarms per step on ``patch_course`` at mu = 0.1, where it
    fell: a limit of 0.5 asks for half of that.)

Trade-off (``tuned.toml``)
    Among the feasible complete trials (the Pareto front of the three objectives over
    them): the fewest falls; among those, the trials whose slip distance is within
    ``tune.slip_tolerance`` (default 10 %) of the least count as tied; among those the
    highest speed, then the lowest trial number (:func:`choose`). Not falling comes first;
    the tolerance keeps a much slower walk from winning on a millimetre of slip
    (``slip_tolerance = 0``: the plain lexicographic order). The first trial of a new study
    is the configuration's own values (the baseline), so that the choice never falls more
    often than the defaults on the tuning walks, if the baseline is feasible.

Execution
    A trial's walks run in ``jobs`` processes (:func:`slipwalk.parallel_runs.run_jobs`; 0: in
    the trial's process), or as Ray tasks with ``--executor ray`` (:mod:`slipwalk.ray_runs`);
    ``workers`` processes run trials at once on the same study, and several ``slipwalk tune``
    commands on the same study cooperate the same way (keep ``workers x jobs`` at most the
    number of cores with the local executor). The study lives in ``DIR/study.db`` (Optuna's RDB
    storage, SQLite) or in the database of ``--storage`` (PostgreSQL, for processes on several
    machines: :mod:`slipwalk.study_storage`), with heartbeats: a trial whose process was killed
    is marked failed by the next worker, and enqueued again once. ``--trials N`` is the number
    of complete trials the study should have: a second call with the same N only exports (and
    finishes the holdout); a larger N adds trials. A worker starts no trial when the complete
    trials and those the other workers are running make N; concurrent workers may still
    overshoot N when one of theirs is started in the same instant. The sampler (multivariate TPE
    with constant liar by default) is seeded with ``--sampler-seed`` plus the worker's index and
    the number of trials already in the study, so that a resumed study does not replay its first
    samples. Inspect a study with Optuna's own command line, e.g. ``optuna trials --storage
    sqlite:///DIR/study.db --study-name slipwalk``.

Resume
    Interrupted (Ctrl-C), a trial is marked failed by Optuna (never complete); the next call
    enqueues its values again and its walks that had finished are reused (a walk's folder,
    ``DIR/walks/<config>/<course>_s<seed>/``, is named by a hash of the trial's values). A
    trial whose walk crashed is failed for good (its error in the trial's user attributes
    and in ``DIR/walks/<config>/tuning.csv``). A trial whose process was killed outright
    stays "running" until its heartbeat is older than 120 s; the next worker to start a trial
    (of this command or of another on the same study) then fails it and Optuna's
    heartbeat-stale trial callback enqueues its values again, once.

Outputs in ``DIR``: ``tune.json`` (the arguments), ``study.db`` (unless ``--storage``),
``walks/`` (the walks of the trials this command ran), ``trials.csv``
(every trial), ``pareto.csv`` (the feasible Pareto front, the chosen trial marked),
``pareto.png``, ``tuned.toml`` (an ``include`` of the first tuning course plus the base
overrides and the chosen values: ``slipwalk walk --config DIR/tuned.toml``), ``holdout.csv``
and ``holdout.json`` (the default and the tuned configuration on held-out courses and
seeds).
"""

from __future__ import annotations

from slipwalk.tune.exports import pareto_figure
from slipwalk.tune.objectives import aggregate, choose, course_speed, pareto_front
from slipwalk.tune.run import quiet_optuna, tune
from slipwalk.tune.spec import DIRECTIONS, OBJECTIVES, CourseSpec, TuneResult, TuneSetup
from slipwalk.tune.trials import baseline_params

__all__ = [
    "DIRECTIONS",
    "OBJECTIVES",
    "CourseSpec",
    "TuneResult",
    "TuneSetup",
    "aggregate",
    "baseline_params",
    "choose",
    "course_speed",
    "pareto_figure",
    "pareto_front",
    "quiet_optuna",
    "tune",
]
