# Longitudinal commute for total-mass estimation (Randon et al.): a fleet car with no
# suspension accelerometers, 210 kg of payload, grades up to 6 %, stops, turns, CAN delays
# and a torque gain error on the bus.
name: commute
vehicle: {preset: altima, payload_kg: 210, payload_x_m: -0.6}
route:
  - {terrain: smooth_asphalt, length_m: 1200, speed_kmh: 50}
  - {terrain: rough_asphalt, length_m: 1500, speed_kmh: 70}
  - {terrain: smooth_asphalt, length_m: 2500, speed_kmh: 90}
  - {terrain: rough_asphalt, length_m: 800, speed_kmh: 40}
stops:
  - {at_m: 600, duration_s: 15}
  - {at_m: 2400, duration_s: 25}
  - {at_m: 5600, duration_s: 10}
grade: [[0, 0], [700, 4], [1500, 6], [2200, -3], [3200, 2], [4500, -5], [5200, 0], [6000, 1]]
turns:
  - {at_m: 300, length_m: 40, radius_m: 25, direction: right}
  - {at_m: 1900, length_m: 150, radius_m: 300, direction: left}
  - {at_m: 5700, length_m: 40, radius_m: 30, direction: left}
sensors: {wheel_speed_scale_error: 0.01, torque_gain_error: 0.04, can_delay_ms: [50, 50]}
messages: [IMU_DATA, IMU_RATES, WHEEL_SPEEDS, ENGINE_EEC1, VEHICLE_CCVS, TRANSMISSION, STEERING, BRAKE, WHEEL_TORQUE, DIAG_MUX]
physics_hz: 1000
formats: [blf]
seed: 2
