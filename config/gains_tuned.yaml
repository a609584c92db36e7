# Tuned by pma-epsmc tune --family: same optimiser, cost, budget and rigs for every controller
# budget 200 evaluations, each on the same 8 rigs drawn with seed 1000 from family pma-bench-v1 (config/rig_family.yaml), with --corners also its corners (the rigs of each law: on its line); optimiser scipy, seed 7, span x/30
# cost over the rigs = mean + 1 x CVaR at 0.75 of the rig costs; the cost of one rig:
# cost = InteERROR + 0.25 MaxERROR + 1e-05 m x (chattering index - 1), steady window, -10 N push from 6 s; + 1 x overshoot beyond 1 mm after a 1.5 s hold at 3 s; + 1 m for each of the two runs on which the oscillation supervisor (default safety.*) trips
# epsmc: cost 32.8215 -> 0.6135 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 302.4 s
# smc: cost 22.2312 -> 2.4214 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 251.7 s
# psmc: cost 2549.8483 -> 7.1102 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 203.0 s
# pid: cost 2134.6675 -> 14.0580 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 265.9 s
# fuzzy: cost 2134.4847 -> 14.3800 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners), 208.0 s
/**/controller:
  ros__parameters:
    epsmc:
      H: 39.6266
      I: 31.3354
      Kp: 179.681
      Gamma: 0.108523
      m_p: 0.000235014
      b_min: 1.0e-09
      sgn_mode: implicit
      anti_windup: conditional
      disturbance: eso
      eso_bandwidth_hz: 9.29483
      eso_hold: at_rest
      eso_rest_speed: 0.002
    smc:
      lam: 30.4758
      lam_i: 0.0
      k: 2.37877
      phi: 0.0498752
      b_min: 1.0e-09
      anti_windup: conditional
    psmc:
      K: 279796000.0
      B: 11858400.0
      L: 1232060000.0
      H: 0.0192948
      F: 74183.3
      p_bias: 100000.0
    pid:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      Kp: 34998900.0
      Ki: 153454000.0
      Kd: 600626.0
      d_setpoint_weight: 0.0
    fuzzy:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      e_scale: 0.0183462
      de_scale: 1.87436
      u_pd: 742529.0
      u_pi: 2820640.0
