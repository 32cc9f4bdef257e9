"""Estimation: the per-POI Kalman filter (Sec. 3.3), sample instants, plan checks, a field.

- :mod:`ftop_core.estimation.kalman`: the filter itself, vectorised over POIs (the one Kalman
  filter of the project: the simulator's monitoring and the estimator node both use it);
- :mod:`ftop_core.estimation.sampling`: the sample-instant grid, the vehicle position at each
  instant from a pose stream, the checks of that stream;
- :mod:`ftop_core.estimation.plan_checks`: what a plan promises (bound, revisit time, loops);
- :mod:`ftop_core.estimation.estimator`: all of the above for a POI set, fed by poses and
  measurements, with clock times as arguments (what ``estimator_node`` runs);
- :mod:`ftop_core.estimation.field`: a seeded random-walk phenomenon and its noisy measurements
  (what ``synthetic_field`` runs).
"""
