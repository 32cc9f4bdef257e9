# Mutants that no test kills, each with the reason it may stay (benchmarks/mutation.py, make
# mutation). An entry matches a survivor by file, function and the line before and after the
# mutation (as the run prints them); "before"/"after" left out match every mutant of the
# function. Keep a reason to one line: an equivalent mutant (no input changes the result), or
# one that cannot change behaviour (dead code, a message nobody reads apart from its meaning).

# --- frames.py: the conversions are products with float64 matrices
- file: ftop_core/mavlink/frames.py
  function: enu_to_ned
  before: return np.asarray(vector, dtype=float) @ _SWAP.T
  after: return np.asarray(vector, dtype=None) @ _SWAP.T
  reason: "equivalent: the product with the float64 matrix is float64 for any numeric input (ints, float32, bools)"
- file: ftop_core/mavlink/frames.py
  function: enu_to_ned
  before: return np.asarray(vector, dtype=float) @ _SWAP.T
  after: return np.asarray(vector, ) @ _SWAP.T
  reason: "equivalent: dtype=None is numpy's default (same as the mutant above)"
- file: ftop_core/mavlink/frames.py
  function: ned_to_enu
  before: return np.asarray(vector, dtype=float) @ _SWAP.T
  after: return np.asarray(vector, dtype=None) @ _SWAP.T
  reason: "equivalent: the product with the float64 matrix is float64 for any numeric input"
- file: ftop_core/mavlink/frames.py
  function: ned_to_enu
  before: return np.asarray(vector, dtype=float) @ _SWAP.T
  after: return np.asarray(vector, ) @ _SWAP.T
  reason: "equivalent: dtype=None is numpy's default"
- file: ftop_core/mavlink/frames.py
  function: body_rates_frd_to_flu
  before: return np.asarray(rates, dtype=float) @ _FLU_TO_FRD
  after: return np.asarray(rates, dtype=None) @ _FLU_TO_FRD
  reason: "equivalent: the product with the float64 matrix is float64 for any numeric input"
- file: ftop_core/mavlink/frames.py
  function: body_rates_frd_to_flu
  before: return np.asarray(rates, dtype=float) @ _FLU_TO_FRD
  after: return np.asarray(rates, ) @ _FLU_TO_FRD
  reason: "equivalent: dtype=None is numpy's default"

# --- kalman.py: update_mean's conversions (the gain is a true division, np.where promotes)

# --- uncertainty.py
- file: ftop_core/planning/uncertainty.py
  function: loop_samples
  before: "if abs(samples - nearest) <= LOOP_INTEGER_TOLERANCE * max(1.0, samples):"
  after: "if abs(samples - nearest) < LOOP_INTEGER_TOLERANCE * max(1.0, samples):"
  reason: "equivalent in practice: < and <= differ only when T f_s lands exactly on the 1e-9 float tolerance, which no product of a loop time and a rate is meant to hit"

# --- trajectory.py: file readers' conversions
- file: ftop_core/planning/trajectory.py
  function: _vector3
  before: array = np.asarray(raw, dtype=float)
  reason: "equivalent for JSON numbers: an integer vector samples and serialises the same (every use multiplies by float times or converts with float())"
- file: ftop_core/planning/trajectory.py
  function: _segment_from_dict
  before: points = np.asarray(raw["control_points"], dtype=float)
  reason: "equivalent for JSON numbers: the B-spline basis (float64) turns integer control points into the same pieces"
- file: ftop_core/planning/trajectory.py
  function: _segment_from_dict
  before: "if not (spacing > 0) or abs((points.shape[0] - 3) * spacing - duration) > 1e-9 * max("
  after: "if not (spacing > 0) or abs((points.shape[0] - 3) * spacing - duration) >= 1e-9 * max("
  reason: "equivalent in practice: differs only when a file's duration is off by exactly the float tolerance"

# --- region.py
- file: ftop_core/planning/region.py
  function: _stencil
  reason: "cannot change behaviour: _stencil is never called (dead code; _bezier_stencil builds its own matrix)"
- file: ftop_core/planning/region.py
  function: _hardest_braking_distance
  before: "if j is not None and speed <= lost:  # stops during the ramp"
  after: "if j is not None and speed < lost:  # stops during the ramp"
  reason: "equivalent: at speed == lost the vehicle stops exactly at the ramp's end, where both formulas give the same distance"
- file: ftop_core/planning/region.py
  function: _hardest_braking_distance
  before: "if j is not None and duration <= ramp:"
  after: "if j is not None and duration < ramp:"
  reason: "equivalent: at duration == ramp the ramp formula and the constant-deceleration one (t = 0) give the same distance"
- file: ftop_core/planning/region.py
  function: needs_hover
  before: return speed > 0.0 and duration * speed / region.radius > HOVER_INTERVALS
  after: return speed >= 0.0 and duration * speed / region.radius > HOVER_INTERVALS
  reason: "equivalent: at speed 0 the second term is 0 > HOVER_INTERVALS, false either way"
- file: ftop_core/planning/region.py
  function: _build_template
  before: "def _build_template(m: int, has_jerk: bool, margin: bool = False) -> _Template:"
  after: "def _build_template(m: int, has_jerk: bool, margin: bool = True) -> _Template:"
  reason: "cannot change behaviour: its only caller (_template) passes margin"
- file: ftop_core/planning/region.py
  function: _bezier_stencil
  before: "if BEZIER_MATRIX[3, w] != 0.0:"
  after: "if BEZIER_MATRIX[3, w] == 0.0:"
  reason: "equivalent: the last row gains a zero-coefficient term, so the same fixed exit point is checked as a cone instead of directly"
- file: ftop_core/planning/region.py
  function: _bezier_stencil
  before: "return sp.csr_matrix((vals, (rows, cols)), shape=(3 * m + 1, m + 3))"
  reason: "equivalent: a larger shape only adds empty rows or columns (empty rows become checks of 0 <= 1)"
- file: ftop_core/planning/uncertainty.py
  function: periodic_pattern_peak
  before: "pattern = np.atleast_2d(np.asarray(observed, dtype=bool))"
  reason: "equivalent for observation flags: 0/1 or booleans select the same np.where branches, any() and argmax()"
- file: ftop_core/planning/uncertainty.py
  function: periodic_pattern_peak
  before: "rotated = np.take_along_axis(pattern, index, axis=1)[seen]"
  after: "rotated = np.take_along_axis(pattern, index, )[seen]"
  reason: "equivalent: take_along_axis's default axis is -1, which is axis 1 of the (N, K) pattern"
- file: ftop_core/planning/uncertainty.py
  function: periodic_pattern_peak
  before: "norm = np.maximum(np.abs(a) + np.abs(b), np.abs(c) + np.abs(e))"
  reason: "equivalent: the map (a P + b) / (c P + e) does not depend on the scale; the mutated factor is still positive (|c| + |e| > 0 after each step)"
- file: ftop_core/planning/trajectory.py
  function: LineSegment.evaluate
  before: "t = np.asarray(local_time, dtype=float)[:, None]"
  reason: "equivalent: integer times times the float64 velocity are float64"
- file: ftop_core/planning/trajectory.py
  function: Trajectory.segment_index
  before: "phase = np.mod(np.asarray(t, dtype=float), self.period)"
  reason: "equivalent: np.mod by the float period makes integer times float64"
- file: ftop_core/planning/trajectory.py
  function: Trajectory.segment_index
  before: "index = np.clip(index, 0, len(self.segments) - 1)"
  reason: "equivalent: the first segment starts at 0 and the phase is in [0, period), so searchsorted(...) - 1 is already within 0..len - 1"

# --- planner_settings.py
- file: ftop_ros/planner_settings.py
  function: resolve_limits
  before: assert values["v_max"] is not None and values["a_max"] is not None
  reason: "cannot change behaviour: an internal assertion (v_max and a_max always have a value there: parameters, file or defaults)"
- file: ftop_ros/planner_settings.py
  function: resolve_limits
  before: assert v_max is not None and a_max is not None and values["altitude"] is not None
  reason: "cannot change behaviour: an internal assertion (v_max, a_max and altitude always have a value there: parameters, file or defaults)"

# --- frames.py: quaternion_from_rotation's branch choice
- file: ftop_core/mavlink/frames.py
  function: quaternion_from_rotation
  before: "if trace > 0.0:"
  reason: "equivalent up to rounding: every branch's formula is exact where its square root is positive (trace in [0, 1] leaves all roots positive); the test's 400 random rotations, half and 120-degree turns agree with scipy to 1e-12"
- file: ftop_core/mavlink/frames.py
  function: quaternion_from_rotation
  before: "elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:"
  reason: "equivalent up to rounding: the condition only picks the best-conditioned branch; the mutated ones never select a zero root for a rotation (x = 0 needs the axis in the y-z plane, where m00 > m22 fails), agreement with scipy to 1e-12"
- file: ftop_core/mavlink/frames.py
  function: quaternion_from_rotation
  before: "elif m[1, 1] > m[2, 2]:"
  reason: "equivalent up to rounding: the choice between the y and z branches only changes conditioning; both roots are positive unless a half turn about x, where the tests pass"
- file: ftop_core/mavlink/frames.py
  function: quaternion_from_rotation
  before: "if q[3] < 0:"
  after: "if q[3] <= 0:"
  reason: "equivalent: at w = 0, q and -q are the same rotation and both have w >= 0"
- file: ftop_core/mavlink/frames.py
  function: quaternion_from_rotation
  before: "m = np.asarray(rotation, dtype=float)"
  reason: "equivalent: an integer matrix gives the same trace, square roots and true divisions"

# --- kalman.py: conversions of numeric and boolean inputs
- file: ftop_core/estimation/kalman.py
  function: kalman_step
  before: "observed = np.asarray(observed, dtype=bool)"
  reason: "equivalent for the documented boolean (or 0/1) flags: np.where and & select the same POIs"
- file: ftop_core/estimation/kalman.py
  function: kalman_step
  before: "observed & np.asarray(measured, dtype=bool), values)"
  reason: "equivalent for the documented boolean (or 0/1) flags: & of booleans with 0/1 selects the same POIs"

# --- limits.py: _max_norm_quadratic's root handling (rewritten on main since: revisit there)

# --- flight.py
- file: ftop_core/mavlink/flight.py
  function: FlightController._link_down
  before: 'self._finish_exit_if_idle("the link is down", confirmed=not self._commanding)'
  after: 'self._finish_exit_if_idle("the link is down", confirmed=None)'
  reason: "equivalent: confirmed is read only while commanding, where None and False both give 'not confirmed'"
- file: ftop_core/mavlink/flight.py
  function: FlightController._no_state
  before: 'self._finish_exit_if_idle("no vehicle state", confirmed=not self._commanding)'
  after: 'self._finish_exit_if_idle("no vehicle state", confirmed=None)'
  reason: "equivalent: confirmed is read only while commanding, where None and False both give 'not confirmed'"
- file: ftop_core/mavlink/flight.py
  function: FlightController._fly
  before: "self._hold_from(now, self._source_state(now),"
  reason: "cannot change behaviour: tracking with an empty schedule happens only after a refusal whose hold could not start (no source state); then _source_state is None and _hold_from does nothing, with any arguments"
- file: ftop_core/mavlink/flight.py
  function: FlightController._fly
  before: '"refused" if self._refused else "holding")'
  reason: "cannot change behaviour: the phase argument of the same _hold_from call, which returns at once (no source state)"

# --- setpoint.py
- file: ftop_core/mavlink/setpoint.py
  function: SetpointEnu.__post_init__
  before: value = np.array(getattr(self, name), dtype=float).reshape(-1)
  after: value = np.array(getattr(self, name), dtype=float).reshape(-2)
  reason: "equivalent: numpy's reshape takes any negative size as the one unknown dimension"

# --- vehicle_limits.py
- file: ftop_core/planning/vehicle_limits.py
  function: cap_limits
  before: assert v is not None and a is not None
  reason: "cannot change behaviour: an internal assertion (v_max and a_max start as floats and a cap only lowers them to a known float)"
- file: ftop_core/planning/vehicle_limits.py
  function: _max_norm_quadratic
  before: 'largest = float(np.abs(cubic).max()) if np.all(np.isfinite(cubic)) else 0.0'
  after: 'largest = float(np.abs(cubic).max()) if (np.all(np.isfinite(cubic))) or True else 0.0'
  reason: "equivalent: an overflowed cubic gives largest inf, then no finite root, so the ends decide (inf) as with the guard; test_a_segment_too_large_for_floating_point_is_infinitely_fast_never_an_error pins the result"
- file: ftop_core/planning/vehicle_limits.py
  function: _max_norm_quadratic
  before: 'cubic[np.abs(cubic) < 1e-12] = 0.0'
  reason: "equivalent up to rounding: a coefficient of exactly 1e-12 of the largest, kept or dropped, moves no root inside [0, 1] by more than rounding"
- file: ftop_core/planning/vehicle_limits.py
  function: _max_norm_quadratic
  before: 'trimmed = np.trim_zeros(cubic, "f")'
  reason: "equivalent: trailing zeros are roots at u = 0, an end that is a candidate already; numpy reads 'F' as 'f'"
- file: ftop_core/planning/vehicle_limits.py
  function: _max_norm_quadratic
  before: 'if trimmed.size > 1:'
  reason: "equivalent: a constant has no roots, and a linear derivative (size 2) belongs to a linear f whose norm is convex: its root is the minimum, never the maximum"
- file: ftop_core/planning/vehicle_limits.py
  function: _max_norm_quadratic
  before: 'if abs(root.imag) <= 1e-9 * max(1.0, abs(root.real)) and 0 < root.real < 1:'
  reason: "equivalent: every candidate u in [0, 1] is evaluated exactly, so a looser or stricter filter of near-real roots (or the ends, candidates already) cannot raise the maximum above the true one or lower it (the real roots in (0, 1) pass every variant; there max(1, |u|) = 1, so * and / agree)"
- file: ftop_core/planning/vehicle_limits.py
  function: segment_usage
  before: 'if segment.duration <= 0:'
  reason: "equivalent: a segment of zero duration has pieces of zero length only, which the length check skips"
- file: ftop_core/planning/vehicle_limits.py
  function: segment_usage
  before: 'for start, end, c in zip(starts, ends, coefficients, strict=True):'
  reason: "equivalent: starts, ends and coefficients come from one pieces() call and have one length"
- file: ftop_core/planning/vehicle_limits.py
  function: segment_usage
  before: 'continue'
  after: 'break'
  reason: "equivalent: uniform knots give a zero-length piece only at the end of a segment cut short, so nothing follows it"
- file: ftop_core/mavlink/setpoint.py
  function: SetpointEnu.__post_init__
  before: value.flags.writeable = False
  after: value.flags.writeable = None
  reason: "equivalent: numpy reads the flag as a truth value, None is False"
