# A small labelled terrain set for 'vehest train-terrain' (Ward and Iagnemma): the five
# trained terrain types at several speeds; each log gets its rows in labels.csv. The
# Altima, so the model trained on it (configs/terrain-model) matches configs/default.yaml.
# (grass is kept out, so a trained model can be checked to call it 'unknown'.)
name: terrain
vehicle: {preset: altima}
messages: [SUSP_ACCEL, VEHICLE_CCVS, WHEEL_SPEEDS, IMU_DATA]
physics_hz: 1000
formats: [blf]
seed: 3
set:
  - route:
      - {terrain: smooth_asphalt, length_m: 160, speed_kmh: 20}
      - {terrain: gravel, length_m: 160, speed_kmh: 20}
      - {terrain: brick, length_m: 160, speed_kmh: 20}
  - route:
      - {terrain: rough_asphalt, length_m: 200, speed_kmh: 45}
      - {terrain: dirt_road, length_m: 200, speed_kmh: 40}
      - {terrain: smooth_asphalt, length_m: 200, speed_kmh: 60}
  - route:
      - {terrain: brick, length_m: 200, speed_kmh: 35}
      - {terrain: dirt_road, length_m: 200, speed_kmh: 25}
      - {terrain: gravel, length_m: 200, speed_kmh: 55}
  - route:
      - {terrain: gravel, length_m: 150, speed_kmh: 15}
      - {terrain: rough_asphalt, length_m: 250, speed_kmh: 80}
      - {terrain: grass, length_m: 120, speed_kmh: 20}
