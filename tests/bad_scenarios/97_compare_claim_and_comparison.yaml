# expect: :4:7: compare.assertions[0]: give either less_than / greater_than or below / above / equals, not both
compare:
  assertions:
    - {metric: rmse_pos, controller: tsmc, below: 0.1, less_than: [aibs]}
