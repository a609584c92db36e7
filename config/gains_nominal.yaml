# Tuned by pma-epsmc tune: same optimiser, cost and budget for every controller
# budget 200 runs of 10 s, span x/30, seed 7, noise seed 1000, nominal rig
# cost = InteERROR + 0.25 MaxERROR + 1e-05 m x (chattering index - 1), steady window, -10 N push from 6 s; + 1 x overshoot beyond 1 mm after a 1.5 s hold at 3 s
# epsmc: cost 0.4632 -> 0.1437 mm-equivalent in 200 runs, 64.7 s
# smc: cost 0.4572 -> 0.1850 mm-equivalent in 200 runs, 59.2 s
# psmc: cost 0.2361 -> 0.1672 mm-equivalent in 200 runs, 56.3 s
# pid: cost 8.9067 -> 0.3741 mm-equivalent in 200 runs, 55.1 s (tuned at 0.3720; 0.3741 since the start offset is bounded, BENCHMARKS.md 15)
# fuzzy: cost 15.6671 -> 0.3831 mm-equivalent in 200 runs, 52.3 s (tuned at 0.3823; 0.3831 since the start offset is bounded, BENCHMARKS.md 15)
/**/controller:
  ros__parameters:
    epsmc:
      H: 19.635
      I: 92.1443
      Kp: 1141.48
      Gamma: 1.08473
      m_p: 0.00233217
      b_min: 1.0e-09
      sgn_mode: implicit
      anti_windup: conditional
    smc:
      lam: 45.8491
      lam_i: 0.0
      k: 0.118292
      phi: 0.0
      b_min: 1.0e-09
      anti_windup: conditional
    psmc:
      K: 24150200.0
      B: 1445720.0
      L: 2637570000.0
      H: 0.0378059
      F: 95714.4
      p_bias: 100000.0
    pid:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      Kp: 77532400.0
      Ki: 914588000.0
      Kd: 743756.0
      d_setpoint_weight: 0.0
    fuzzy:
      p_bias: 100000.0
      anti_windup: back_calculation
      tracking_tau: 0.02
      e_scale: 0.0147891
      de_scale: 1.53491
      u_pd: 995730.0
      u_pi: 10724400.0
