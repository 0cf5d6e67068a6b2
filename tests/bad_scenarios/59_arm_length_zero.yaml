# expect: :3:15: vehicle.arm_length: must be >= 0.001 m, got 0
vehicle:
  arm_length: 0
