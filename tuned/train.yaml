# The equal-budget protocol's training set (issue 11, docs/reproduction.md): every controller is tuned by
#   qsmc tune tuned/train.yaml --controller KIND --out tuned/KIND.yaml
# on the same flights with the same budget. The flights: the hexagon with the Table 3 disturbance and the
# Table 4 model error, no Table 5 fault (tuned/train_hexagon_disturbed.yaml), at three seeds, each seed
# drawing the disturbance's phase on x and y. Cases 1-3 are held out (qsmc tune checks they fly none of
# the training flights; Case 0, without the disturbance, is checked too).
scenarios: [train_hexagon_disturbed.yaml]
seeds: [1, 2, 3]
draws:
  - {key: disturbance.force.x.sine.phase, uniform: [0.0, 6.283185307179586]}
  - {key: disturbance.force.y.sine.phase, uniform: [0.0, 6.283185307179586]}
trials: 80
sampler_seed: 0
batch: 4
held_out: [../scenarios/case0_hexagon_nofault.yaml, ../scenarios/hexagon_fault.yaml, ../scenarios/spiral_fault.yaml, ../scenarios/hexagon_noise.yaml]
