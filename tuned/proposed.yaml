# Gains of proposed chosen by qsmc tune; name this file in a scenario as
#   controller: {kind: proposed, gains_file: <this file>}   or   compare.gains.proposed.gains_file
# (relative to the scenario file). --set on a gain overrides the value here.
kind: proposed
source: "qsmc tune tuned/train.yaml --controller proposed: best of 80 trials (trial 59), objective 0.000616145 m"
gains:
  position_xy:
    beta: 2.496811399173114
    K: 19.121386005822227
    eta: 0.13571945588548612
    boundary: 0.163209357586812
  position_z:
    beta: 0.33042139311148594
    k: 315.7451450354625
    eta: 441.7380515964912
    boundary: 0.5531050628994746
  attitude:
    beta: 0.08795130963075755
    K: 28.600200848341643
    K1: 3.3508213804637643
    eta0: 2.4395266219083847
    a: 0.4490363354906812
    beta0: 1.3425324738441733
    delta0: 6.272647148459885
    boundary: 0.007297409766362313
  shaping:
    omega_n: 61.794892378886104
