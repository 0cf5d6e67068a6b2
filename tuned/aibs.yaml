# Gains of aibs chosen by qsmc tune; name this file in a scenario as
#   controller: {kind: aibs, gains_file: <this file>}   or   compare.gains.aibs.gains_file
# (relative to the scenario file). --set on a gain overrides the value here.
kind: aibs
source: "qsmc tune tuned/train.yaml --controller aibs: best of 80 trials (trial 79), objective 0.00100592 m"
gains:
  position_xy:
    c1: 30.34689464909658
    c2: 5.846929507872253
    lam: 6.437224947367085
    gamma: 4.3375317090154
    boundary: 0.021230826778074658
  position_z:
    c1: 1.1884237082838798
    c2: 28.030291205719983
    lam: 50.16733364241553
    gamma: 12.774686735688356
    boundary: 0.12017740593978274
  attitude:
    c1: 14.73351433181005
    k1: 71.32428285613518
    k2: 12.651736274987512
    k3: 34.53354472735841
    gamma_rho: 406.86334569331177
    boundary: 0.12419502444883403
  shaping:
    omega_n: 53.168058886153176
