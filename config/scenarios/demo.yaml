# ftop demo mission (make demo): six POIs on a 60 m x 50 m field, flown at 10 m by a small
# quadrotor within ArduCopter's default GUIDED shaping (PSC_JERK_NE 5 m/s^3, ATC_ANGLE_MAX 30
# deg, WP_SPD 10 m/s, WP_ACC 2.5 m/s^2). About a 45 s loop. Positions: metres ENU from the
# vehicle's home; POIs on the ground (z = 0).
sampling: {rate_hz: 1.0}
vehicle: {v_max: 5.0, a_max: 2.5, j_max: 4.0, altitude: 10.0}
pois:
  - {id: well, position: [0.0, 0.0, 0.0], radius: 6.0, process_noise: 0.5, measurement_noise: 2.0}
  - {id: pump, position: [25.0, -8.0, 0.0], radius: 6.0, process_noise: 0.3, measurement_noise: 2.0}
  - {id: gate, position: [52.0, 2.0, 0.0], radius: 6.0, process_noise: 0.5, measurement_noise: 2.0}
  - {id: silo, position: [50.0, 32.0, 0.0], radius: 6.0, process_noise: 0.2, measurement_noise: 2.0}
  - {id: barn, position: [22.0, 40.0, 0.0], radius: 6.0, process_noise: 0.4, measurement_noise: 2.0}
  - {id: pond, position: [-4.0, 28.0, 0.0], radius: 6.0, process_noise: 0.4, measurement_noise: 2.0}
