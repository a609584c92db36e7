# Tuned by pma-epsmc tune --family: same optimiser, cost, budget and rigs for every controller
# budget 200 evaluations, each on the same 8 rigs drawn with seed 1000 from family pma-bench-v1 (config/rig_family.yaml), with --corners also its corners (the rigs of each law: on its line); optimiser scipy, seed 7, span x/30
# cost over the rigs = mean + 1 x CVaR at 0.75 of the rig costs; the cost of one rig:
# cost = InteERROR + 0.25 MaxERROR + 1e-05 m x (chattering index - 1), steady window, -10 N push from 6 s; + 1 x overshoot beyond 1 mm after a 1.5 s hold at 3 s
# epsmc: cost 19.2103 -> 0.2493 mm-equivalent in 200 evaluations, 301.5 s
# smc: cost 22.2312 -> 2.7466 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 1206.2 s (tuned phi 0.00365215 m/s; shipped phi = k / lam, Slotine & Li's balance: the tuned one tripped the oscillation supervisor starting from rest on the nominal rig, BENCHMARKS.md section 14)
# psmc: cost 5.4273 -> 0.8217 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 737.3 s
# pid: cost 15.6293 -> 13.2002 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 598.0 s
# fuzzy: cost 8.5892 -> 6.9145 mm-equivalent in 200 evaluations, 378.4 s
/**/controller:
  ros__parameters:
    epsmc:
      H: 23.1249
      I: 24.7492
      Kp: 399.803
      Gamma: 0.233158
      m_p: 0.000229132
      b_min: 1.0e-09
      sgn_mode: implicit
      anti_windup: conditional
      disturbance: eso
      eso_bandwidth_hz: 11.2478
      eso_hold: at_rest
      eso_rest_speed: 0.002
    smc:
      lam: 30.7247
      lam_i: 0.0
      k: 2.55816
      phi: 0.0832604
      b_min: 1.0e-09
      anti_windup: conditional
    psmc:
      K: 20820500.0
      B: 859556.0
      L: 631061000.0
      H: 0.56606
      F: 168225.0
      p_bias: 100000.0
    pid:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      Kp: 52211500.0
      Ki: 208217000.0
      Kd: 558808.0
      d_setpoint_weight: 0.0
    fuzzy:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      e_scale: 0.0196349
      de_scale: 0.60669
      u_pd: 948935.0
      u_pi: 9320840.0
