# Identified by pma-epsmc identify on 2026-12-12T05:08:31+00:00
# data: SimRig (nominal pma-bench-v1), 60 s, seed 0
# validation fit 98.5 % (NRMSE, held-out 18000 samples), estimation fit 98.7 %
# scale: F1 declared as 0.0025 N/Pa; only ratios to M are identified and
# the control law depends only on them (M is an effective mass: valve lag included)
/**:
  ros__parameters:
    model:
      M: 91.76013156455488
      K0: 28150.788874433067
      K1: -0.027782453326332484
      F0: 887.5926624826875
      F1: 0.0025
      B0i: 3634.235992586565
      B1i: -0.0012927784477854472
      B0d: 2587.8386834250277
      B1d: -0.001542884822529547
      g: 9.81
