# The active controller's survival of a total rotor loss, as what it is: a distribution (issue #24, point 6).
#   qsmc sweep sweeps/total_rotor_loss_seeds.yaml        (40 flights of 43 s, Python loop; docs/active_ftc.md says the cost)
# One flight cannot carry the claim: whether the tilt stays below qsmc's 80° crash limit in the ~0.3 s after the loss is
# decided by the attitude, rates and disturbance at that instant (a 1e-9 m change of the initial position flipped it in
# 2 of 10 flights of scenarios/total_rotor_loss.yaml last round). So the claim is stated over the lost rotor, the onset
# and the seed of the turbulence, with a 95 % Wilson lower bound. It was fixed before this sweep was flown:
#   ftc survives at least 30 s after the complete loss of any one rotor in hover at 1 m (3 m/s wind with moderate
#   turbulence, the Table 3 disturbance, the Table 4 model error, the spinning-flight vehicle), and from 10 s after
#   the loss on it holds the hover point within 0.5 m (metrics.lost_band from metrics.settle = 22.8 s: 10 s after the
#   later onset). The bound: the Table 3 force (0.2 N at 2 rad/s) through the failsafe's position loop
#   (k_p = k_d = 2) moves the vehicle by 0.11 m, the relaxed-hover circle is 6 mm, the spin-period average delays the
#   feedback by 0.14 s; 0.5 m leaves the rest to the decay of the recovery's excursion (1-2 m) and the integral.
name: total_rotor_loss_seeds
description: >-
  ftc (the proposed controller until the detector fires, then relaxed hover with the gyroscopic recovery) hovering at
  1 m on the total_rotor_loss vehicle; rotor 1-4 lost completely at 12.0 or 12.8 s (two phases of the Table 3
  disturbance); 3 m/s wind with moderate Dryden turbulence drawn from the seed. Success: no crash, and the position
  error within 0.5 m from t = 22.8 s to the end (43 s: at least 30 s after the loss).
scenario: ../scenarios/total_rotor_loss.yaml
controllers: [ftc]
set:
  duration: 43.0                              # s: >= 30 s after the loss
  trajectory: {kind: waypoints, waypoints: [{t: 0, pos: [0, 0, 1]}]}   # hover at 1 m (yaw 0)
  wind.mean: [3.0, 0.0, 0.0]                  # m/s
  wind.turbulence.intensity: moderate
  metrics.settle: 22.8                        # s: the hold is judged from 10 s after the later onset
  metrics.lost_band: 0.5                      # m: the hover-point bound above
seeds: {start: 1, count: 5}
grid:
  faults.rotors[0].rotor: [1, 2, 3, 4]
  faults.onset: [12.0, 12.8]                  # s
summary:
  metrics: [max_post, rmse_post, crash_time]
worst: {k: 2, by: max_post}
assertions:                    # fixed before the sweep was flown (above)
  - {controller: ftc, stat: success_low, at_least: 0.8}   # Wilson 95 % lower bound of the success rate
  - {controller: ftc, stat: crash_rate, at_most: 0.1}     # survival: at most 4 of 40 crash
