# The training scenario of the equal-budget protocol (tuned/train.yaml, docs/reproduction.md): Case 0's
# hexagon (eqs. 58-61) with the Table 3 disturbance and the Table 4 model error, and no Table 5 fault, so
# nothing of Cases 1-3's faults or noise is seen while tuning. Every seed of tuned/train.yaml draws the
# disturbance's phase on x and y (the sinusoid's phase is not part of the paper's threat model).
name: train_hexagon_disturbed
description: "Training: hexagon, Table 3 disturbance, Table 4 model error, no fault"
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
  kind: hexagon           # eqs. 58-61, continuous reading
  speed: 0.05             # m/s
  altitude: 0.5           # m (the paper's NED z_ref = -0.5)
  yaw_steps: [[0, 0.0], [20, 0.5], [60, 0.0]]   # [t s, yaw rad], eq. 61

disturbance:              # Table 3, world-frame force in N; the phases are drawn per seed
  force:
    x: {sine: {amplitude: 0.1, omega: 2.0, phase: 0.0}}
    y: {sine: {amplitude: 0.2, omega: 2.0, phase: 0.0}}
    z: 0.0

faults:                   # none: Table 5 is held out
  onset: 40.0             # s
  rotor_speed: []

controller:
  kind: proposed          # STATSMC (x, y) + TSMC (z) + STABATSMC (attitude)
  position_xy: {A: 7, B: 5, beta: 0.5, K: 1.0, eta: 1.0, boundary: 0.05, nu_max: 5.0}
  position_z: {A: 5, B: 3, beta: 0.05, k: 100.0, eta: 150.0, boundary: 2.0}
  attitude: {A: 7, B: 5, beta: 0.05, K: 5.0, K1: 20.0, eta0: 5.0, a: 3.0, c: 0.01, beta0: 3.0, delta0: 2.0,
             mu: 0.05, eta_max: 200.0, boundary: 0.05, nu_max: 500.0}
  shaping: {max_tilt: 0.6, min_lift: 1.0, omega_n: 25.0, zeta: 1.0}

assertions: []            # a training scenario states no claim

metrics:                  # the objective's settle time and lost-control band (qsmc/tune.py)
  settle: 10.0            # s
  lost_band: 1.0          # m

output:
  rrd: null               # default runs/<name>.rrd
  log_rate_hz: 1000.0     # Hz of the rows sent to the .rrd (full rate)
