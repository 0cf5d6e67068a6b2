# The equal-budget protocol's training set (issue 11, docs/reproduction.md): every controller is tuned by
#   qsmc tune tuned/train.yaml --controller KIND --out tuned/KIND.yaml
# on the same flights with the same budget (scripts/equal_budget.py runs all four). The flights: Case 0
# (the hexagon, no disturbance, no model error) and the hexagon with the Table 3 disturbance and the Table 4
# model error (tuned/train_hexagon_disturbed.yaml), no Table 5 fault and no noise, at three seeds; each seed
# draws the disturbance's phase on x and y. Case 0 has nothing a seed changes, so it flies once per trial
# and counts three times: the objective weighs the nominal and the disturbed hexagon alike. Cases 1-3 are
# held out (qsmc tune checks that they fly none of the training flights).
scenarios: [../scenarios/case0_hexagon_nofault.yaml, train_hexagon_disturbed.yaml]
seeds: [1, 2, 3]
draws:
  - {key: disturbance.force.x.sine.phase, uniform: [0.0, 6.283185307179586], only: [train_hexagon_disturbed.yaml]}
  - {key: disturbance.force.y.sine.phase, uniform: [0.0, 6.283185307179586], only: [train_hexagon_disturbed.yaml]}
trials: 80
sampler_seed: 0
batch: 4
unseeded: [../scenarios/case0_hexagon_nofault.yaml]
held_out: [../scenarios/hexagon_fault.yaml, ../scenarios/spiral_fault.yaml, ../scenarios/hexagon_noise.yaml]
