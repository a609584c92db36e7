# Families of simulated rigs for robust tuning and the robustness benchmark:
#   pma-epsmc tune --family config/rig_family.yaml            (draws with the tuner's seed, 1000)
#   pma-epsmc bench --family config/rig_family.yaml --seed 0  (draws with another seed)
# Read by pma_epsmc.experiments.family (its docstring is the format's reference).
#
# One entry per base rig, keyed by the rig's name; `rig` is its file, relative to this
# one. Each item of `vary` draws one number uniformly in its range and applies it to
# every key listed: `scale` multiplies the base rig's values by it, `value` sets them.
# Keys are the rig file's own parameter names (plant.*, valve.*, sensor.*). Every draw
# also gets its own sensor-noise seed. The N draws of a seed are a Latin hypercube:
# each range cut in N equal slices holds one draw, so even 8 rigs span every range.
#
# Why these ranges: the muscle's coefficients of a PMA of the same type differ from
# muscle to muscle and with temperature and wear by tens of per cent (the issue asks
# for at least +/-20 %: a model identified on one muscle then drives another); a
# patient's limb adds 0-2 kg; an ITV1030-class valve's response is 30-80 ms with 3-10 ms
# of dead time depending on tubing length and volume; a draw-wire or LVDT sensor's
# noise is 0.01-0.05 mm.
families:
  pma-bench-v1:
    rig: rig_nominal.yaml
    vary:
      - keys: [plant.K0_low, plant.K1_low, plant.K0_high, plant.K1_high]
        scale: [0.8, 1.2]
        what: stiffness K(P), both pieces by one factor (eq. 3; stays continuous at P_K)
      - keys: [plant.F1]
        scale: [0.8, 1.2]
        what: contractile force per pressure F1 (eq. 5)
      - keys: [plant.B_i, plant.B_d_low, plant.B0_d_high, plant.B1_d_high]
        scale: [0.8, 1.2]
        what: damping B, inflating and deflating, by one factor (eq. 4)
      - keys: [plant.load]
        value: [0.0, 2.0]
        what: mass hung on the muscle (a limb), kg
      - keys: [valve.tau]
        value: [0.03, 0.08]
        what: valve lag time constant, s
      - keys: [valve.dead_time]
        value: [0.003, 0.010]
        what: valve dead time, s
      - keys: [sensor.noise_std]
        value: [1.0e-5, 5.0e-5]
        what: position sensor noise (standard deviation), m
    # Rigs at the ends of the ranges above that 8 random draws rarely reach together, for
    # the robust tuning to see (`pma-epsmc tune --family --corners`; the bench draws only):
    # `at` is each vary entry's place in its range, in vary's order (0 low end, 1 high end).
    # Found as the rigs that lose the reference (steady MaxERROR > 5 mm) with the first
    # robust gains: a model that overrates the muscle, or underrates it (F1/K 0.67 or 1.5
    # of the model's), and a stiff, underdamped, heavy joint behind a long dead time and a
    # fast valve (the least filtered delay), where high-gain loops limit-cycle.
    corners:
      - at: [1, 0, 1, 1, 1, 1, 1]
        what: stiff, weak, damped muscle, 2 kg, slowest valve (80 ms, 10 ms), most noise
      - at: [0, 1, 0, 0, 1, 1, 1]
        what: soft, strong, underdamped muscle, no load, slowest valve, most noise
      - at: [1, 1, 0, 1, 0, 1, 1]
        what: stiff, strong, underdamped muscle, 2 kg, 30 ms valve lag, 10 ms dead time
  # The second plant (issue 9, part 1). Read only when asked for
  # (`--plant config/rig_v2.yaml --family config/rig_family.yaml`), so this file works
  # before rig_v2.yaml exists; test/test_family.py checks every entry whose rig file is
  # shipped. The muscle keys assume v2 keeps v1's names for K, F1 and B; its own terms
  # (hysteresis width, guide friction, drift, patient) are to be added here with the
  # names rig_v2.yaml gives them, as the same kind of items.
  pma-bench-v2:
    rig: rig_v2.yaml
    vary:
      - keys: [plant.K0_low, plant.K1_low, plant.K0_high, plant.K1_high]
        scale: [0.8, 1.2]
        what: stiffness K(P), both pieces by one factor
      - keys: [plant.F1]
        scale: [0.8, 1.2]
        what: contractile force per pressure F1
      - keys: [plant.B_i, plant.B_d_low, plant.B0_d_high, plant.B1_d_high]
        scale: [0.8, 1.2]
        what: damping B by one factor
      - keys: [plant.load]
        value: [0.0, 2.0]
        what: mass hung on the muscle, kg
      - keys: [valve.tau]
        value: [0.03, 0.08]
        what: valve lag time constant, s
      - keys: [valve.dead_time]
        value: [0.003, 0.010]
        what: valve dead time, s
      - keys: [sensor.noise_std]
        value: [1.0e-5, 5.0e-5]
        what: position sensor noise (standard deviation), m
