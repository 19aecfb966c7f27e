# Mixed-terrain ride for the sprung-mass estimators: the Altima of Pence et al.
name: mixed_ride
vehicle: {preset: altima}
route:
  - {terrain: smooth_asphalt, length_m: 350, speed_kmh: 55}
  - {terrain: rough_asphalt, length_m: 350, speed_kmh: 45}
  - {terrain: dirt_road, length_m: 300, speed_kmh: 35}
  - {terrain: gravel, length_m: 300, speed_kmh: 40}
  - {terrain: brick, length_m: 200, speed_kmh: 30}
events:
  - {type: pothole, at_m: 500}
  - {type: speed_bump, at_m: 900}
  - {type: rail_crossing, at_m: 1300}
stops:
  - {at_m: 1000, duration_s: 4}
grade: [[0, 0], [500, 3], [1000, -2], [1500, 0]]
turns:
  - {at_m: 250, length_m: 70, radius_m: 120, direction: left}
  - {at_m: 1150, length_m: 50, radius_m: 60, direction: right}
sensors: {accel_noise: 0.05, accel_bias: 0.1, can_delay_ms: [20, 10]}
physics_hz: 1000
formats: [blf]
seed: 1
