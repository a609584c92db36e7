# Start point of the robust tuning (pma-epsmc tune --family --start THIS FILE): the
# nominally tuned gains (gains_nominal.yaml) with what each law's robust variant adds,
# switched on at a rule-of-thumb value that the tuning then searches around (x/30):
#   epsmc: disturbance eso (the lumped disturbance of eq. 6 estimated and cancelled),
#          eso_bandwidth_hz 3 (a decade above the reference, below the valve's corner),
#          eso_hold at_rest (the estimate is held while the command saturates, or while
#          the proxy's sliding force is overpowered with the joint at rest, as a held
#          joint is: held whenever the proxy is overpowered, it froze while a lagging
#          joint needed it and EPSMC lost the reference on 2 of 50 bench rigs, 30 of 50
#          on the 1 Hz sine; BENCHMARKS.md section 11);
#   psmc, pid, fuzzy: as nominal (their integral action and anti-windup are already on,
#          PSMC's force limit F is searched);
#   smc:   lam as nominal, with the textbook boundary layer of BENCHMARKS.md section 5:
#          k 1.5 m/s^2 (above the |d| of a 10 % model error) and phi = k / lam (Slotine
#          & Li's balance), so phi is searched too; no integral (lam_i 0): with
#          lam_i = lam^2 / 4 the tuning without the corners ended at 2.61 mm-equivalent,
#          and on the bench's model-error rigs any lam_i (50-400 1/s^2) lost the 1 Hz
#          sine (section 14). The conventional SMC (phi 0, the nominal k 0.118) lost the
#          reference on the family's corners (section 14).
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
      disturbance: eso
      eso_bandwidth_hz: 3.0
      eso_hold: at_rest
    smc:
      lam: 45.8491
      lam_i: 0.0
      k: 1.5
      phi: 0.0327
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
