# The demo's mid-flight change (make demo publishes these POIs on `pois` after the first loop):
# the pump is dropped, a mill is added in the middle of the field and the barn's process noise
# grows from 0.4 to 0.5. Every id that survives keeps its estimate in estimator_node.
sampling: {rate_hz: 1.0}
vehicle: {v_max: 5.0, a_max: 2.5, j_max: 4.0, altitude: 10.0}
pois:
  - {id: well, position: [0.0, 0.0, 0.0], radius: 6.0, process_noise: 0.5, measurement_noise: 2.0}
  - {id: mill, position: [26.0, 14.0, 0.0], radius: 6.0, process_noise: 0.3, measurement_noise: 2.0}
  - {id: gate, position: [52.0, 2.0, 0.0], radius: 6.0, process_noise: 0.5, measurement_noise: 2.0}
  - {id: silo, position: [50.0, 32.0, 0.0], radius: 6.0, process_noise: 0.2, measurement_noise: 2.0}
  - {id: barn, position: [22.0, 40.0, 0.0], radius: 6.0, process_noise: 0.5, measurement_noise: 2.0}
  - {id: pond, position: [-4.0, 28.0, 0.0], radius: 6.0, process_noise: 0.4, measurement_noise: 2.0}
