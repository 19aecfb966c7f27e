# Mixed-terrain ride for the sprung-mass estimators: the Altima of Pence et al.
name: mixed_ride
vehicle: {preset: altima}
route:
  - {terrain: smooth_asphalt, length_m: 500, speed_kmh: 60}
  - {terrain: rough_asphalt, length_m: 500, speed_kmh: 50}
  - {terrain: dirt_road, length_m: 400, speed_kmh: 35}
  - {terrain: gravel, length_m: 400, speed_kmh: 40}
  - {terrain: brick, length_m: 300, speed_kmh: 30}
events:
  - {type: pothole, at_m: 700}
  - {type: speed_bump, at_m: 1250}
  - {type: rail_crossing, at_m: 1900}
stops:
  - {at_m: 1400, duration_s: 5}
grade: [[0, 0], [600, 3], [1200, -2], [2100, 0]]
turns:
  - {at_m: 300, length_m: 80, radius_m: 120, direction: left}
  - {at_m: 1600, length_m: 60, radius_m: 60, direction: right}
sensors: {accel_noise: 0.05, accel_bias: 0.1, can_delay_ms: [50, 20], torque_gain_error: 0.0}
physics_hz: 1000
formats: [blf]
seed: 1
