# expect: :3:3: compare.recovery_band: moved to metrics.recovery.band
compare:
  recovery_band: 0.2
