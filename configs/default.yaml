# vehest default config: the demo vehicle bus (configs/vehest_demo.dbc) onto canonical channels.
# Paths are relative to this file.
vehicle:
  preset: altima            # vehicle parameters are used by the estimators (later issues)
sources:
  dbc: [vehest_demo.dbc]
  mcap_time: log_time       # or: header (use the message header stamp)
channels:
  accel_z_body: {signal: SUSP_ACCEL.AccZ_Body}
  accel_z_fl: {signal: SUSP_ACCEL.AccZ_FL}
  accel_z_fr: {signal: SUSP_ACCEL.AccZ_FR}
  accel_z_rl: {signal: SUSP_ACCEL.AccZ_RL}
  accel_z_rr: {signal: SUSP_ACCEL.AccZ_RR}
  accel_x: {signal: IMU_DATA.AccX}
  accel_y: {signal: IMU_DATA.AccY}
  yaw_rate: {signal: IMU_DATA.YawRate}          # deg/s in the DBC, converted to rad/s
  pitch_rate: {signal: IMU_RATES.PitchRate}
  roll_rate: {signal: IMU_RATES.RollRate}
  speed: {signal: VEHICLE_CCVS.VehSpeed}         # km/h in the DBC
  wheel_speed_fl: {signal: WHEEL_SPEEDS.WhlSpd_FL}
  wheel_speed_fr: {signal: WHEEL_SPEEDS.WhlSpd_FR}
  wheel_speed_rl: {signal: WHEEL_SPEEDS.WhlSpd_RL}
  wheel_speed_rr: {signal: WHEEL_SPEEDS.WhlSpd_RR}
  wheel_torque: {signal: WHEEL_TORQUE.WheelTorque}
  engine_torque: {signal: ENGINE_EEC1.EngTorque}
  engine_speed: {signal: ENGINE_EEC1.EngSpeed}   # rpm
  gear: {signal: TRANSMISSION.Gear}
  brake: {signal: BRAKE.BrakePedal}
  clutch: {signal: VEHICLE_CCVS.ClutchSwitch}
  steering_angle: {signal: STEERING.SteerAngle, unit: deg}
resample:
  rate_hz: 100
  max_gap_s: 0.5
