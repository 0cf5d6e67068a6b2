# expect: :3:3: compare.settle: moved to metrics.settle
compare:
  settle: 5.0
