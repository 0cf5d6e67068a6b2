# Case 2 of Zhang et al., Drones 2025, 9, 82 (Section 4.3): the spiral of eqs. 62-65 with the
# sinusoidal disturbance of Table 3, the model error of Table 4 and the rotor-speed drops of
# Table 5 from t > 40 s. Every value is spelled out; see docs/scenarios.md for each key.
name: spiral_fault
description: "Case 2: spiral, Table 3 disturbance, Table 4 model error, Table 5 rotor faults from t > 40 s"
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

model_error:              # Table 4, in the plant only
  mass: 0.0265            # kg
  inertia: [8.725e-5, -8.725e-5, 0.0]    # kg m^2

trajectory:
  kind: spiral            # eqs. 62-65: x = r sin(w t), y = r cos(w t) - r, altitude = climb_rate * t
  radius: 0.5             # m
  omega: 0.5              # rad/s
  climb_rate: 0.025       # m/s (the paper's NED z_ref = -0.025 t)
  yaw_steps: [[0, 0.0], [20, 0.5], [60, 0.0]]   # [t s, yaw rad], eq. 65

disturbance:              # Table 3, world-frame force in N
  force:
    x: {sine: {amplitude: 0.1, omega: 2.0}}
    y: {sine: {amplitude: 0.2, omega: 2.0}}
    z: 0.0

faults:                   # Table 5: omega_actual = clip(omega_cmd + delta, 0, omega_max) for t > onset
  onset: 40.0             # s
  rotor_speed:
    - rotor: 1            # -(100 sin t + 100)
      delta: {sum: [{sine: {amplitude: -100.0, omega: 1.0}}, -100.0]}
    - rotor: 2
      delta: -100.0
    - rotor: 3            # -200 sin(0.5 t)
      delta: {sine: {amplitude: -200.0, omega: 0.5}}

controller:
  kind: proposed          # STATSMC (x, y) + TSMC (z) + STABATSMC (attitude)
  position_xy: {A: 7, B: 5, beta: 0.5, K: 1.0, eta: 1.0, boundary: 0.05, nu_max: 5.0}
  position_z: {A: 5, B: 3, beta: 0.05, k: 100.0, eta: 150.0, boundary: 2.0}
  attitude: {A: 7, B: 5, beta: 0.05, K: 5.0, K1: 20.0, eta0: 5.0, a: 3.0, c: 0.01, beta0: 3.0, delta0: 2.0,
             mu: 0.05, eta_max: 200.0, boundary: 0.05, nu_max: 500.0}
  shaping: {max_tilt: 0.6, min_lift: 1.0, omega_n: 25.0, zeta: 1.0}

assertions:               # every flight, whichever controller flies; bounds set from measured values with margin
  - {metric: crashed, equals: false}
  - {metric: max_pos_error, after: 45.0, below: 0.40}      # m; measured 0.29
  - {metric: rmse_pos, after: 45.0, below: 0.20}           # m; measured 0.146
  - {metric: rmse_att, after: 10.0, below: 0.04}           # rad; measured 0.028

metrics:                  # how every metric is defined, for qsmc run, the assertions and qsmc compare alike
  settle: 10.0            # s: the take-off ends; the tracking (t >= 10 s) and pre-fault (10-40 s) windows start here
  recovery:
    band: 0.2             # m: above every controller's pre-fault max error (the Table 3 disturbance alone
                          # moves the proposed controller by up to 0.16 m), so recovery measures the fault
    hold: 5.0             # s: recovered only if in the band from then to the end, for at least this long
  lost_band: 1.0          # m: "lost control" once the position error exceeds this

compare:                  # qsmc compare (docs/baselines.md); baselines fly their documented default gains
  controllers: [proposed, tsmc, btsmc, aibs]
  assertions:             # the paper's claims (Section 4.3); FAIL = not reproduced here (docs/reproduction.md)
    - {metric: recovery_time, controller: proposed, less_than: [aibs]}     # AIBS "requiring a longer recovery time"
    - {metric: rmse_pos, after: 40.0, controller: proposed, less_than: [aibs]}   # "tracks ... more accurately"
    - {metric: rmse_att, after: 10.0, controller: proposed, less_than: [aibs]}   # "... trajectory and attitude"

output:
  rrd: null               # default runs/<name>.rrd
  log_rate_hz: 1000.0     # Hz of the rows sent to the .rrd (full rate)
