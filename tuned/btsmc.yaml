# Gains of btsmc chosen by qsmc tune; name this file in a scenario as
#   controller: {kind: btsmc, gains_file: <this file>}   or   compare.gains.btsmc.gains_file
# (relative to the scenario file). --set on a gain overrides the value here.
kind: btsmc
source: "qsmc tune tuned/train.yaml --controller btsmc: best of 80 trials (trial 54), objective 0.00081984 m"
gains:
  position_xy:
    beta: 1.7437889343629713
    K1: 16.653964384706004
    k: 5.765595948534304
    eta: 0.27850826670060264
  position_z:
    beta: 1.116119345067157
    K1: 11.043054946026698
    k: 0.7242765244569352
    eta: 2.212643202021358
  attitude:
    beta: 0.008010554556170163
    K1: 53.9484153927047
    k: 30.289068224132627
    eta: 9.526946693268627
  shaping:
    omega_n: 52.90691957779906
