# expect: :4:7: compare.assertions[0]: a compare assertion needs either less_than / greater_than (a list of controllers) or a bound on tsmc
compare:
  assertions:
    - {metric: crashed, controller: tsmc}
