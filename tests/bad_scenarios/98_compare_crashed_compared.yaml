# expect: :4:7: compare.assertions[0]: 'crashed' is not compared between controllers; compare crash_time
compare:
  assertions:
    - {metric: crashed, controller: tsmc, less_than: [aibs]}
