# Tuned by pma-epsmc tune --family: same optimiser, cost, budget and rigs for every controller
# budget 200 evaluations, each on the same 8 rigs drawn with seed 1000 from family pma-bench-v1 (config/rig_family.yaml), with --corners also its corners (the rigs of each law: on its line); optimiser scipy, seed 7, span x/30, start config/gains_robust_start.yaml, also config/gains_tuned.yaml
# cost over the rigs = mean + 1 x CVaR at 0.75 of the drawn rigs' costs + each corner's cost beyond 20 mm-equivalent; the cost of one rig:
# cost = InteERROR + 0.25 MaxERROR + 1e-05 m x (chattering index - 1), steady window, -10 N push from 6 s; + 1 x overshoot beyond 1 mm after a 1.5 s hold at 3 s; + 0.05 MaxERROR of a 3 s 1 Hz sine from rest (steady window), 1 m if above 5 mm; + 1 m for each run on which the oscillation supervisor (default safety.*) trips
# epsmc: cost 3270.8570 -> 0.4164 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners under the cap), 248.7 s
# smc: cost 1012.0747 -> 983.1995 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners under the cap), 232.0 s
# psmc: cost 7953.7759 -> 0.7787 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners under the cap), 169.8 s
# pid: cost 8993.3329 -> 9.3271 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners under the cap), 158.4 s
# fuzzy: cost 8867.9323 -> 9.8878 mm-equivalent in 200 evaluations on 11 rigs (8 drawn + 3 corners under the cap), 148.4 s
/**/controller:
  ros__parameters:
    epsmc:
      H: 36.1326
      I: 3.08889
      Kp: 576.375
      Gamma: 0.607202
      m_p: 0.00225093
      b_min: 1.0e-09
      sgn_mode: implicit
      anti_windup: conditional
      disturbance: eso
      eso_bandwidth_hz: 10.9829
      eso_hold: at_rest
      eso_rest_speed: 0.002
    smc:
      lam: 22.4418
      lam_i: 0.0
      k: 2.52589
      phi: 0.0324566
      b_min: 1.0e-09
      anti_windup: conditional
    psmc:
      K: 17223200.0
      B: 1219030.0
      L: 848393000.0
      H: 0.535594
      F: 185254.0
      p_bias: 100000.0
    pid:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      Kp: 35807100.0
      Ki: 147427000.0
      Kd: 582670.0
      d_setpoint_weight: 0.0
    fuzzy:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      e_scale: 0.116603
      de_scale: 0.786278
      u_pd: 725010.0
      u_pi: 17711200.0
