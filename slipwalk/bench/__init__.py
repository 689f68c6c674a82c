"""``slipwalk bench``: the benchmarks and the cross-checks against placo.

:mod:`.suites` runs them (:func:`~slipwalk.bench.suites.run_bench`): the slip predictor,
the controller's tick, the QP through every qpsolvers backend, placo's DynamicsSolver
(:mod:`.placo_dynamics`) and WalkPatternGenerator (:mod:`.placo_crosscheck`), section 4.3's
contact forces (:mod:`.contact_force`) and every stage of a logged walk's tick
(:mod:`.loop`).
"""
