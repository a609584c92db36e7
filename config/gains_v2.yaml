# Tuned by pma-epsmc tune: same optimiser, cost and budget for every controller
# budget 200 runs of 10 s, span x/30, seed 7, noise seed 1000, rig pma-bench-v2 (config/rig_v2.yaml), model config/model_v2.yaml, start config/gains_robust_start.yaml
# cost = InteERROR + 0.25 MaxERROR + 1e-05 m x (chattering index - 1), steady window, -10 N push from 6 s; + 1 x overshoot beyond 1 mm after a 1.5 s hold at 3 s
# epsmc: cost 10.6471 -> 0.2726 mm-equivalent in 200 runs, 374.6 s
# smc: cost 9.2641 -> 0.4904 mm-equivalent in 200 runs, 312.2 s
# psmc: cost 5.7378 -> 0.2972 mm-equivalent in 200 runs, 213.1 s
# pid: cost 13.9223 -> 6.5626 mm-equivalent in 200 runs, 152.8 s
# fuzzy: cost 13.0893 -> 5.9678 mm-equivalent in 200 runs, 116.4 s
/**/controller:
  ros__parameters:
    epsmc:
      H: 13.0868
      I: 9.7223
      Kp: 353.988
      Gamma: 0.092735
      m_p: 0.0139485
      b_min: 1.0e-09
      sgn_mode: implicit
      anti_windup: conditional
      disturbance: eso
      eso_bandwidth_hz: 1.10094
      eso_hold: at_rest
      eso_rest_speed: 0.002
    smc:
      lam: 12.3717
      lam_i: 0.0
      k: 0.0798253
      phi: 0.0
      b_min: 1.0e-09
      anti_windup: conditional
    psmc:
      K: 17494100.0
      B: 1463570.0
      L: 1038350000.0
      H: 0.329794
      F: 107735.0
      p_bias: 100000.0
    pid:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      Kp: 41447400.0
      Ki: 107873000.0
      Kd: 1282780.0
      d_setpoint_weight: 0.0
    fuzzy:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      e_scale: 0.443666
      de_scale: 0.063376
      u_pd: 82316.8
      u_pi: 2986510.0
