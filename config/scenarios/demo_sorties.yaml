# Sorties (tests/test_sorties_flight.py, make demo ENDURANCE=...): the three POIs of demo_small,
# a base south-west of them, ~100 s of battery at 20 % reserve (sorties of up to 80 s), 45 s turnaround.
sampling: {rate_hz: 1.0}
vehicle: {v_max: 5.0, a_max: 2.5, j_max: 4.0, altitude: 10.0, endurance_s: 100.0, reserve: 0.2}
base: {position: [-10.0, -10.0, 0.0], turnaround_s: 45.0}
pois:
  - {id: well, position: [0.0, 0.0, 0.0], radius: 6.0, process_noise: 0.5, measurement_noise: 2.0}
  - {id: pump, position: [24.0, -6.0, 0.0], radius: 6.0, process_noise: 0.3, measurement_noise: 2.0}
  - {id: gate, position: [16.0, 18.0, 0.0], radius: 6.0, process_noise: 0.4, measurement_noise: 2.0}
