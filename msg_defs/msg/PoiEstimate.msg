# The estimator's state of one POI at one sample instant (an element of PoiEstimateArray).

# POI id (as in ftop_msgs/PointOfInterest.id).
string id

# Posterior mean of the POI's state at the instant, in the unit of the state.
float64 mean

# Posterior variance at the instant (after the instant's update), (unit of the state)^2.
float64 variance

# Variance just before the instant's update: the largest variance over the sample interval that
# ends at the instant (the variance grows linearly between instants). This is what the
# planner's bound (planned_peak_variance) bounds.
float64 prior_variance

# The planner's steady-state peak variance for this POI (from the latest trajectory in force);
# NaN when there is no trajectory or it does not list this POI.
float64 planned_peak_variance

# Stamp of the last sample instant at which the POI was observed (zero: never).
builtin_interfaces/Time last_observed

# Number of sample instants at which the POI was observed in the current loop window
# (PoiEstimateArray.loop_start).
uint32 observations_current_loop
