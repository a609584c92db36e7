# pma-bench-v2: the second simulated rig (SimRig), SI units, pressures gauge in Pa.
# Written by `python -m pma_epsmc.sim.hysteretic` from the declarations of
# pma_epsmc.sim.hysteretic.HystereticParams; test/test_plant_v2.py checks it.
# Load with RigParams.load(path), `--plant config/rig_v2.yaml` (bench, tune, identify) or as
# the sim node's rig_file. pma-bench-v1 (config/rig_nominal.yaml) stays the paper's rig.
# valve.*, sensor.*, dt: v1's (ITV1030 set-point response, GA-75 on a 12-bit ADC).
# plant.mass .. plant.x_max: v1's muscle, Serres et al. (2009), Comput Methods Biomech
# Biomed Engin 12(4), converted to SI (pma_epsmc/sim/plant.py).
# The rest of plant.*, each with its source (Liu et al. 2017: Strojniski vestnik
# 63(1):56-64; SMC: ITV electro-pneumatic regulator catalogue; ISO 6358 and ISO 8778;
# Rollon: Mono Rail catalogue; Winter 2009: Biomechanics and Motor Control of Human
# Movement, 4th ed.; MacKay et al. 1986: J Biomech 19(3):231-238; Tondu 2012: J Intell
# Mater Syst Struct 23(3):225-253):
#   plant.hysteresis_width [Pa]: major-loop width of the pressure hysteresis P_eff = H[P_m]
#       at mid-range, growing with the pressure from 0 at the valve minimum (braid friction:
#       Tondu 2012) (structure: Liu et al. 2017 modified Prandtl-Ishlinskii; value: 10-20 %
#       of the stroke at no load)
#   plant.hysteresis_asymmetry: skew of the loop: the descending (> 0) or ascending (< 0)
#       branch bulges by up to this times width/2 at mid-range (asymmetric PMA loops, Liu et
#       al. 2017)
#   plant.hysteresis_operators: play operators in H, thresholds evenly spaced up to the
#       widest
#   plant.friction_coulomb [N]: sliding friction of the joint's guide: two seals 2 x 0.2 N
#       plus mu 0.0025 of a 40 N normal load (Rollon Mono Rail MRS20)
#   plant.friction_static [N]: breakaway (static) friction of the guide, >= Coulomb ('almost
#       identical' to the moving friction, Rollon Mono Rail; 1.2x chosen)
#   plant.friction_viscous [N s/m]: viscous friction of the guide's lubricant (no published
#       value; chosen, < 0.2 % of the muscle's damping)
#   plant.supply_pressure [Pa]: supply to the valve (SMC ITV: supply >= set pressure + 0.1
#       MPa; 0.5 MPa range)
#   plant.fill_conductance [m^3/(s Pa)]: ISO 6358 sonic conductance supply -> muscle
#       (ITV1000: 200 L/min ANR at 1.0 -> 0.6 MPa, SMC catalogue)
#   plant.exhaust_conductance [m^3/(s Pa)]: ISO 6358 sonic conductance muscle -> atmosphere
#       (relief flow unpublished: the fill figure)
#   plant.critical_ratio: ISO 6358 critical pressure ratio b (unpublished for the ITV: ideal
#       nozzle, 0.528)
#   plant.volume [m^3]: air volume behind the valve: DMSP-20-200N (63 cm^3) plus 1 m of 4 mm
#       tubing
#   plant.polytropic_index: polytropic index of the air in the muscle (adiabatic: 1.4)
#   plant.drift_F1: largest relative drift of F1 (seeded, smooth; a few per cent)
#   plant.drift_K: largest relative drift of K (seeded, smooth; a few per cent)
#   plant.drift_time [s]: time between independent drift values (cosine-interpolated)
#   plant.drift_seed: seed of the drift of F1 and K
#   plant.patient_mass [kg]: limb's inertia at the muscle: forearm and hand (Winter 2009, 75
#       kg, 1.75 m) I / r^2 at r = 50 mm (moves, does not weigh: arm supported)
#   plant.patient_stiffness [N/m]: limb's passive stiffness at the muscle: relaxed elbow ~2
#       N m/rad (order of MacKay et al. 1986, J Biomech 19(3)) / (50 mm)^2
#   plant.patient_damping [N s/m]: limb's passive damping at the muscle: relaxed elbow ~0.2
#       N m s/rad (order of MacKay et al. 1986) / (50 mm)^2
#   plant.patient_force [N]: standard deviation of the patient's slow voluntary force at the
#       muscle (chosen: 0.25 N m at the elbow)
#   plant.patient_bandwidth [Hz]: bandwidth of the voluntary force (independent values every
#       1/(2 bandwidth), cosine-interpolated)
#   plant.patient_seed: seed of the voluntary force
#   plant.substeps: pieces per step while the flow limits the pressure (numerical)
/**:
  ros__parameters:
    dt: 0.001
    seed: 0
    name: pma-bench-v2
    plant:
      kind: hysteretic
      mass: 0.3
      load: 0.0
      g: 9.81
      K0_low: 32700.0
      K1_low: -0.0321
      K0_high: 17000.0
      K1_high: 0.0179
      P_K: 314000.0
      F0: -11.6
      F1: 0.00291
      B_i: 2900.0
      B_d_low: 1570.0
      B0_d_high: 311.0
      B1_d_high: 0.00338
      P_B: 372000.0
      x_min: -0.005
      x_max: 0.05
      hysteresis_width: 35000.0
      hysteresis_asymmetry: 0.5
      hysteresis_operators: 8
      friction_coulomb: 0.5
      friction_static: 0.6
      friction_viscous: 2.0
      supply_pressure: 600000.0
      fill_conductance: 3.11e-09
      exhaust_conductance: 3.11e-09
      critical_ratio: 0.528
      volume: 7.54e-05
      polytropic_index: 1.4
      drift_F1: 0.03
      drift_K: 0.03
      drift_time: 300.0
      drift_seed: 0
      patient_mass: 29.5
      patient_stiffness: 800.0
      patient_damping: 80.0
      patient_force: 5.0
      patient_bandwidth: 0.5
      patient_seed: 0
      substeps: 8
    valve:
      p_min: 5000.0
      p_max: 500000.0
      dac_bits: 12
      v_full_scale: 5.0
      tau: 0.04
      dead_time: 0.005
    sensor:
      range_m: 0.15
      adc_bits: 12
      noise_std: 2.0e-05
      offset: 0.01
