# Case 0 of Zhang et al., Drones 2025, 9, 82 (Section 4.1): the hexagon of eqs. 58-61 with no
# fault, no disturbance and no model error. Every value is spelled out; see docs/scenarios.md.
name: case0_hexagon_nofault
description: "Case 0: hexagon, no fault, no disturbance, no model error"
seed: 1
duration: 80.0            # s

sim:
  timestep: 0.001         # s, 1 kHz physics
  integrator: euler
  control_rate_hz: 1000   # Hz, the controller runs every physics step

vehicle:                  # nominal values the controller is given (Table 1; C_M and omega_max from [40])
  mass: 0.41              # kg
  inertia: [1.45e-3, 1.45e-3, 2.52e-3]   # kg m^2
  arm_length: 0.145       # m
  c_t: 1.9e-6             # N s^2
  c_m: 1.92e-8            # N m s^2  (Table 1 prints 1.5e-3; see docs/model.md)
  c_f: 5.6e-4             # N s/m
  omega_max: 1200.0       # rad/s
  gravity: 9.78           # m/s^2

model_error:              # none in Case 0 (Table 4 is used from Case 1 on)
  mass: 0.0               # kg
  inertia: [0.0, 0.0, 0.0]               # kg m^2

trajectory:
  kind: hexagon           # eqs. 58-61, continuous reading
  speed: 0.05             # m/s
  altitude: 0.5           # m (the paper's NED z_ref = -0.5)
  yaw_steps: [[0, 0.0], [20, 0.5], [60, 0.0]]   # [t s, yaw rad], eq. 61

disturbance:              # none in Case 0
  force: {x: 0.0, y: 0.0, z: 0.0}

faults:                   # none in Case 0
  onset: 40.0             # s
  rotor_speed: []

controller:
  kind: proposed          # STATSMC (x, y) + TSMC (z) + STABATSMC (attitude)
  position_xy: {A: 7, B: 5, beta: 0.5, K: 1.0, eta: 1.0, boundary: 0.05, nu_max: 5.0}
  position_z: {A: 5, B: 3, beta: 0.05, k: 100.0, eta: 150.0, boundary: 2.0}
  attitude: {A: 7, B: 5, beta: 0.05, K: 5.0, K1: 20.0, eta0: 5.0, a: 3.0, c: 0.01, beta0: 3.0, delta0: 2.0,
             mu: 0.05, eta_max: 200.0, boundary: 0.05, nu_max: 500.0}
  shaping: {max_tilt: 0.6, min_lift: 1.0, omega_n: 25.0, zeta: 1.0}

assertions:               # every flight, whichever controller flies; bounds set from measured values with margin
  - {metric: crashed, equals: false}
  - {metric: rmse_pos, after: 10.0, below: 0.005}          # m; measured 0.002
  - {metric: max_pos_error, after: 10.0, below: 0.03}      # m; measured 0.019
  - {metric: rmse_att, after: 10.0, below: 0.04}           # rad; measured 0.025
  # the proposed controller's only: TSMC and BTSMC switch (sgn) by design, which the paper says (compare:)
  - {metric: chattering_index, after: 10.0, below: 0.3, controller: proposed}   # N m/s; measured 0.15

metrics:                  # how every metric is defined, for qsmc run, the assertions and qsmc compare alike
  settle: 10.0            # s: the take-off ends; the tracking window (t >= 10 s) starts here

compare:                  # qsmc compare (docs/baselines.md); baselines fly their documented default gains
  controllers: [proposed, tsmc, btsmc, aibs]
  assertions:             # the paper's claims (Section 4.1)
    # "All these control methods can achieve ... accurate tracking of the desired trajectory"
    - {metric: crashed, controller: tsmc, equals: false}
    - {metric: crashed, controller: btsmc, equals: false}
    - {metric: crashed, controller: aibs, equals: false}
    - {metric: rmse_pos, after: 10.0, controller: tsmc, below: 0.02}    # m
    - {metric: rmse_pos, after: 10.0, controller: btsmc, below: 0.02}   # m
    - {metric: rmse_pos, after: 10.0, controller: aibs, below: 0.02}    # m
    # "the attitude angle responses of TSMC and BTSMC exist chattering"
    - {metric: chattering_index, after: 10.0, controller: proposed, less_than: [tsmc, btsmc]}

output:
  rrd: null               # default runs/<name>.rrd
  log_rate_hz: 1000.0     # Hz of the rows sent to the .rrd (full rate)
