# expect: :4:3: trajectory.yaw_steps: not used by waypoints, which set their own yaw
trajectory:
  kind: waypoints
  yaw_steps: [[0, 0.0], [20, 0.5]]
  waypoints:
    - {t: 0.0, pos: [0.0, 0.0, 0.5], yaw: 0.0}
