# expect: :3:11: duration: 1e+10 control steps of measurement noise (drawn up front) need about 1.6 TB of memory;
# a flight has no step cap (its log and .rrd are streamed), but the noise is drawn for every control step up front
duration: 1e7
noise: {roll: {variance: 1e-4}}
