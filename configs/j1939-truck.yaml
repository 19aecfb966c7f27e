# vehest config for heavy trucks and buses on J1939: the parameter groups mass estimation uses
# (j1939-truck.dbc, written from the SAE J1939-71 SPN definitions) onto canonical channels.
# J1939 matching is automatic (the DBC says ProtocolType J1939): messages are matched by PGN,
# whatever their priority and sender; a parameter group sent by several ECUs is kept apart by
# source address (source_address: N chooses; vehest info LOG --dbc ... shows who sends what).
# Error and not-available values (0xFE/0xFF) are missing values, not numbers.
#
#   vehest estimate truck.mf4 -c configs/j1939-truck.yaml
vehicle:
  preset: tractor_semitrailer   # 4x2 tractor + 3-axle semitrailer; put your truck's values here
  # final_drive: 2.64           # the axle ratio: needed to turn the gearbox ratio into wheel torque
sources:
  dbc: [j1939-truck.dbc]
channels:               # all optional: a truck that does not send a group just lacks its channels
  speed: {signal: CCVS1.WheelBasedVehicleSpeed}                       # SPN 84, km/h
  engine_speed: {signal: EEC1.EngSpeed, required: false}              # SPN 190, rpm
  engine_torque_fraction: {signal: EEC1.ActualEngPercentTorque, required: false}        # SPN 513, % (indicated)
  friction_torque_fraction: {signal: EEC3.NominalFrictionPercentTorque, required: false}  # SPN 514, %
  engine_reference_torque: {signal: EC1.EngReferenceTorque, required: false}            # SPN 544 (multi-packet)
  engine_brake_torque_fraction: {signal: ERC1.ActualRetarderPercentTorque, source_address: 15, required: false}
  engine_brake_reference_torque: {signal: RC.ReferenceRetarderTorque, source_address: 15, required: false}
  retarder_torque_fraction: {signal: ERC1.ActualRetarderPercentTorque, source_address: 16, required: false}
  retarder_reference_torque: {signal: RC.ReferenceRetarderTorque, source_address: 16, required: false}
  gear: {signal: ETC2.TransCurrentGear, required: false}              # SPN 523; 251 (park) is not a gear
  gear_ratio: {signal: ETC2.TransActualGearRatio, required: false}    # SPN 526
  output_shaft_speed: {signal: ETC1.TransOutputShaftSpeed, required: false}  # SPN 191
  brake: {signal: CCVS1.BrakeSwitch, required: false}                 # SPN 597
  clutch: {signal: CCVS1.ClutchSwitch, required: false}               # SPN 598
  accel_x: {signal: VDC2.LongitudinalAcceleration, required: false}   # SPN 1810, where the truck has it
  accel_y: {signal: VDC2.LateralAcceleration, required: false}        # SPN 1809
  yaw_rate: {signal: VDC2.YawRate, required: false}                   # SPN 1808
  steering_angle: {signal: VDC2.SteerWheelAngle, required: false}     # SPN 1807, the steering wheel's
  wheel_speed_fl: {signal: HRW.FrontAxleLeftWheelSpeed, required: false}
  wheel_speed_fr: {signal: HRW.FrontAxleRightWheelSpeed, required: false}
  wheel_speed_rl: {signal: HRW.RearAxleLeftWheelSpeed, required: false}
  wheel_speed_rr: {signal: HRW.RearAxleRightWheelSpeed, required: false}
  altitude: {signal: VDS.Altitude, required: false}                  # SPN 580: the grade without an IMU
  vehicle_weight_reported: {signal: CVW.GrossCombinationVehicleWeight, required: false}  # SPN 1760
resample:
  rate_hz: 20               # J1939's fastest groups of interest are 20 ms (EEC1) to 100 ms (CCVS1, ETC2)
  max_gap_s: 1.0
pipeline:
  # total mass from the powertrain: flywheel torque (actual - friction) x reference, plus the engine
  # brake, through the reported gear ratio and the axle, plus the driveline retarder; the grade
  # from accel_x (VDC2) where the truck has it, else from GNSS altitude (VDS)
  - longitudinal: {optional: true}
