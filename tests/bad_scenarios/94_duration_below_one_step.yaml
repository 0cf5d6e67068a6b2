# expect: :3:11: duration: duration = 0.0004 s is shorter than one timestep (0.001 s)
sim: {timestep: 0.001}
duration: 0.0004
