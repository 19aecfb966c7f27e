# vehest default config: the demo vehicle bus (configs/vehest_demo.dbc) onto canonical channels.
# Paths are relative to this file.
vehicle:
  preset: altima            # spec-sheet values; any key here overrides the preset's (units in the names)
sources:
  dbc: [vehest_demo.dbc]
  mcap_time: log_time       # or: header (use the message header stamp)
channels:               # required: false = a log without it just lacks the channel
  accel_z_body: {signal: SUSP_ACCEL.AccZ_Body, required: false}
  accel_z_fl: {signal: SUSP_ACCEL.AccZ_FL, required: false}
  accel_z_fr: {signal: SUSP_ACCEL.AccZ_FR, required: false}
  accel_z_rl: {signal: SUSP_ACCEL.AccZ_RL, required: false}
  accel_z_rr: {signal: SUSP_ACCEL.AccZ_RR, required: false}
  accel_x: {signal: IMU_DATA.AccX, required: false}
  accel_y: {signal: IMU_DATA.AccY, required: false}
  yaw_rate: {signal: IMU_DATA.YawRate, required: false}          # deg/s in the DBC, converted to rad/s
  pitch_rate: {signal: IMU_RATES.PitchRate, required: false}
  roll_rate: {signal: IMU_RATES.RollRate, required: false}
  speed: {signal: VEHICLE_CCVS.VehSpeed}         # km/h in the DBC
  wheel_speed_fl: {signal: WHEEL_SPEEDS.WhlSpd_FL, required: false}
  wheel_speed_fr: {signal: WHEEL_SPEEDS.WhlSpd_FR, required: false}
  wheel_speed_rl: {signal: WHEEL_SPEEDS.WhlSpd_RL, required: false}
  wheel_speed_rr: {signal: WHEEL_SPEEDS.WhlSpd_RR, required: false}
  wheel_torque: {signal: WHEEL_TORQUE.WheelTorque, required: false}
  engine_torque: {signal: ENGINE_EEC1.EngTorque, required: false}
  engine_speed: {signal: ENGINE_EEC1.EngSpeed, required: false}   # rpm
  gear: {signal: TRANSMISSION.Gear, required: false}
  brake: {signal: BRAKE.BrakePedal, required: false}
  clutch: {signal: VEHICLE_CCVS.ClutchSwitch, required: false}
  steering_angle: {signal: STEERING.SteerAngle, unit: deg, required: false}
resample:
  rate_hz: 100
  max_gap_s: 0.5
pipeline:                   # in order; without this section every step the channels allow runs
  - prefilter: {cutoff_hz: 5, zeta: 0.7, rate_hz: 100, bias_tau_s: 20}
  # optional: skipped (with a warning) on trips without suspension accelerometers
  - pc_ml: {order: 2, p: auto, optional: true}   # p raised 3, 5, 7, 9 until the estimate stops moving
  - pc_ml: {order: 4, p: auto, optional: true}   # with pitch (pc_ml_pitch): 3.0 % worst on our Altima, sd 5.5 % on randomised vehicles (1.7 % told their true rates)
  - rls: {w_radps: 9.0, optional: true}
  - ekf: {r_m2ps4: 0.2, optional: true}
  # total mass from longitudinal dynamics (speed, accel_x, wheel or engine torque); physical
  # force model from the vehicle preset, or `model: <folder>` from `vehest calibrate-longitudinal`
  - longitudinal: {optional: true}
  # terrain along the trip from the front-left wheel accelerometer (read again at 500 Hz); the
  # model was trained on sample_logs/terrain with:
  #   vehest train-terrain sample_logs/terrain -c configs/default.yaml -o configs/terrain-model --exclude grass
  - terrain: {model: terrain-model, optional: true}
  # one total mass from the suspension and the powertrain (appended last when not given)
  - fusion: {unsprung_sd_kg: 10, z: 2.58, combine: select}   # the better-supported method, the other a check
