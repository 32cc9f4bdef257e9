# The short end-to-end flight of the test suite (tests/test_demo.py): the demo's vehicle and
# limits, three POIs around the take-off point; about a 25 s loop.
sampling: {rate_hz: 1.0}
vehicle: {v_max: 5.0, a_max: 2.5, j_max: 4.0, altitude: 10.0}
pois:
  - {id: well, position: [0.0, 0.0, 0.0], radius: 6.0, process_noise: 0.5, measurement_noise: 2.0}
  - {id: pump, position: [24.0, -6.0, 0.0], radius: 6.0, process_noise: 0.3, measurement_noise: 2.0}
  - {id: gate, position: [16.0, 18.0, 0.0], radius: 6.0, process_noise: 0.4, measurement_noise: 2.0}
