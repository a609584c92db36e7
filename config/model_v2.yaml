# Identified by pma-epsmc identify on 2026-12-15T11:09:52+00:00
# data: SimRig (config/rig_v2.yaml), 60 s, seed 0
# validation fit 89.3 % (NRMSE, held-out 18000 samples), estimation fit 90.4 %
# scale: F1 declared as 0.0025 N/Pa; only ratios to M are identified and
# the control law depends only on them (M is an effective mass: valve lag included)
/**:
  ros__parameters:
    model:
      M: 449.0124974969766
      K0: 31077.44431955081
      K1: -0.03761947889293064
      F0: 4410.541328417734
      F1: 0.0025
      B0i: 4416.7030833691915
      B1i: 0.012109997574343261
      B0d: 677.9363025223869
      B1d: 0.03312179832494162
      g: 9.81
