# The loss-of-effectiveness envelope of a learned hover policy against the proposed controller and AIBS
# (docs/learning.md): one rotor (each of the four in turn) loses k of its thrust and drag torque at an onset
# drawn in [1, 5] s, from none to beyond the training range (k <= 0.5), on scenarios/hover_loe.yaml (hover at
# 1 m with the Table 4 model error).
#   qsmc sweep loe_envelope_policy          (from any directory, in a checkout or from a wheel: the shipped sweep by
#                                            name; or its path, sweeps/loe_envelope_policy.yaml)
# The files this sweep names are relative to it (scenario: ../scenarios/...), as a scenario's own are; the policy is
# the shipped one by name (policies/hover_loe_ppo.onnx). A --set on the command line is relative to the current
# directory: qsmc sweep loe_envelope_policy --set compare.gains.policy.path=my_policy.onnx
name: loe_envelope_policy
description: >-
  Hover at 1 m (Table 4 model error); rotor 1, 2, 3 or 4 loses k = 0 to 0.8 of its effectiveness at an onset
  drawn uniformly in [1, 5] s (two draws); 10 s flights. The policy (policies/hover_loe_ppo.onnx, PPO, trained on
  k in [0, 0.5] by examples/train_ppo.py) against the proposed controller and the AIBS reconstruction, each with its
  default gains.
scenario: ../scenarios/hover_loe.yaml
controllers: [proposed, aibs, policy]
set:
  compare.gains.policy.path: hover_loe_ppo     # the shipped policy, policies/hover_loe_ppo.onnx
grid:
  faults.rotors[0].k: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
  faults.rotors[0].rotor: [1, 2, 3, 4]
random:
  samples: 2
  seed: 0
  draws:
    faults.onset: {uniform: [1.0, 5.0]}     # s
summary:
  metrics: [rmse_post, max_post, recovery_time]
figures:
  - {x: "faults.rotors[0].k", stat: failure_rate}
  - {x: "faults.rotors[0].k", y: "faults.rotors[0].rotor", stat: failure_rate}
worst: {k: 3, by: max_post}
