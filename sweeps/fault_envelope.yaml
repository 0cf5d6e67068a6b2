# The fault-tolerance envelope of the four controllers (docs/sweeps.md): a constant rotor-speed drop
# on rotor 1, from none into the crash region, crossed with the fault onset, at three noise seeds.
#   qsmc sweep sweeps/fault_envelope.yaml          (468 flights of 40 s; a few minutes on 2 cores)
# Base: Case 1 (hexagon_fault: Table 3 disturbance, Table 4 model error), its Table 5 faults replaced by
# one constant delta, plus a small attitude measurement noise so that the seeds differ.
name: fault_envelope
description: >-
  Constant rotor-speed drop Δω on rotor 1 (0 to -700 rad/s; hover is about 734 rad/s, omega_max 1200 rad/s)
  at onset 12, 20 or 28 s, on the Case 1 hexagon with the Table 3 disturbance and Table 4 model error, and
  Gaussian roll/pitch measurement noise (std 0.01 rad) drawn from the seed. Flights are 40 s (the paper's
  are 80 s): every onset leaves at least 12 s after the fault; in the committed run every loss of control
  showed within 7.7 s of it.
scenario: ../scenarios/hexagon_fault.yaml
controllers: [proposed, tsmc, btsmc, aibs]   # each with its qsmc compare gains (docs/baselines.md)
set:
  duration: 40.0                             # s
  faults.rotor_speed: [{rotor: 1, delta: 0.0}]
  noise.roll.variance: 1.0e-4                # rad^2
  noise.pitch.variance: 1.0e-4
seeds: [1, 2, 3]
grid:
  faults.rotor_speed[0].delta: [0.0, -100.0, -200.0, -250.0, -300.0, -350.0, -375.0, -400.0, -425.0, -450.0,
                                -500.0, -600.0, -700.0]   # rad/s
  faults.onset: [12.0, 20.0, 28.0]           # s
summary:
  metrics: [rmse_post, max_post, recovery_time]
figures:
  - {x: "faults.rotor_speed[0].delta", y: faults.onset, stat: failure_rate}
  - {x: "faults.rotor_speed[0].delta", stat: failure_rate}
  - {x: "faults.rotor_speed[0].delta", stat: crash_rate}
worst: {k: 3, by: max_post}
assertions:                                  # what the committed summary (docs/fault_envelope.md) shows
  - {controller: each, stat: success_rate, at_least: 1.0, where: {"faults.rotor_speed[0].delta": [0.0, -100.0, -200.0]}}
  - {controller: each, stat: crash_rate, at_least: 0.9, where: {"faults.rotor_speed[0].delta": -700.0}}
