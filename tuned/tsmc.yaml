# Gains of tsmc chosen by qsmc tune; name this file in a scenario as
#   controller: {kind: tsmc, gains_file: <this file>}   or   compare.gains.tsmc.gains_file
# (relative to the scenario file). --set on a gain overrides the value here.
kind: tsmc
source: "qsmc tune tuned/train.yaml --controller tsmc: best of 80 trials (trial 58), objective 0.000865787 m"
gains:
  position_xy:
    beta: 4.836497882394932
    k: 291.4536513707449
    eta: 0.01672388836624837
  position_z:
    beta: 0.3548256420112722
    k: 981.7180077567328
    eta: 26.960391058459674
    boundary: 1.2149816557073478
  attitude:
    beta: 15.07794331441197
    k: 19904.20096576497
    eta: 0.10757922074046108
  shaping:
    omega_n: 50.94346191558613
