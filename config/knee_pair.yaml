# Antagonistic knee: the sim's pair, the controller that drives it and a gait reference, in
# one loadable ROS parameter file (SI units, Pa, rad):
#   pma-epsmc run sim --ros-args --params-file config/knee_pair.yaml
#   pma-epsmc run controller --ros-args --params-file config/knee_pair.yaml
#   pma-epsmc run reference --ros-args --params-file config/knee_pair.yaml
# or, instead of the sim, the driver on the pair's two-valve board (docs/wiring.md,
# "Antagonistic pair"; backend emulated: the emulator of that board, started by the driver):
#   pma-epsmc run driver --ros-args --params-file config/knee_pair.yaml
# Offline: pma_epsmc.sim.pair.PairParams.load(path) reads the sim's pair.* (test/test_pair.py
# checks that it equals PairParams(): the code's defaults are this knee).
#
# Muscles: the paper's type, the v1 rig's fit of a FESTO DMSP-20 fluidic muscle (Serres et al.
#   2009, Comput Methods Biomech Biomed Engin 12(4); contraction limit 25 % of a 200 mm muscle,
#   FESTO DMSP datasheet) - pma_epsmc.sim.plant.PlantParams defaults, one per side.
# Pulley and pretension: in the range of the antagonistic PPAM knee of Beyl et al. 2009,
#   "Design and control of a lower limb exoskeleton for robot-assisted gait training",
#   Applied Bionics and Biomechanics 6(2) 229-243 (muscles on a lever/pulley around the knee).
#   r = 20 mm keeps both muscles inside their stroke (-5..50 mm) over 1-64 deg with
#   x_pre = 6 mm at q0 = 32.5 deg (middle of the 5-60 deg gait range).
# Segment (shank + foot, "leg and foot" of Dempster's table as adapted by Winter 2009,
#   Biomechanics and Motor Control of Human Movement, 4th ed., table 4.1) of a 75 kg,
#   1.75 m adult: mass 0.061 * 75 = 4.575 kg; knee to medial malleolus 0.246 * 1.75 = 0.43 m;
#   COM 0.606 * 0.43 = 0.261 m from the knee; radius of gyration about the knee
#   0.735 * 0.43 = 0.316 m, so I = 4.575 * 0.316^2 = 0.457 kg m^2.
# Angle: knee flexion, 0 = straight, thigh held vertical: gravity torque -m g l_com sin(q).
# Sensor: a 14-bit absolute magnetic encoder on the joint (e.g. AS5048A, 16384 counts per turn:
#   0.022 deg), no white noise; offset = reading at q = 0, room below 0.
#
# Controller: the law sees the arc length r q [m] through joint.kind revolute, radius = the
#   pulley's (docs/ros-interface.md, "Antagonistic pair"); its model.* was identified on this
#   pair by benchmarks/bench_knee_pair.py's procedure (pma_epsmc.experiments.identify on
#   JointRig: 60 s excitation 120-380 kPa of the law's command at co-contraction 150 kPa,
#   validation fit 87.6 %); EPSMC's gains were tuned there on the pair (80 evaluations on
#   another gait-like profile, 8-55 deg, 2.2 s cycle, another noise seed; BENCHMARKS.md
#   section 8) from EpsmcGains' defaults, which epsmc.* pins (without them the node would take
#   gains_file's, the single muscle's: its disturbance observer, which the knee's tuning never
#   ran, rebounds 12 deg after a push released by interaction.*, BENCHMARKS.md section 12);
#   H then raised from the tuned 7.82741 to 2 sqrt(I), I as tuned: eq. 11 in eq. 6 leaves
#   the joint's error e'' + H e' + I e = -Kp (p - x) - d, and once a large error has the
#   proxy dragged along with the joint (its sliding force overpowered: Gamma / Kp = 8 um)
#   the coupling is small and the tuned H damped that return at 0.35 of critical: a push
#   let go came back 26 % past the hold and swung twice (BENCHMARKS.md section 12).
#   Critically damped it comes back without overshoot; the gait's steady errors offline
#   0.64 / 0.25 deg (tuned H: 0.64 / 0.20; test/test_interaction_knee.py);
#   the other laws' gains are not set here (gains_file's are the single muscle's, and the
#   oscillation supervisor trips on some of them: take them from the benchmark's output).
#   Limits in rad: the workspace 3.4-61.9 deg inside the muscles' stops (1.0-64.0 deg),
#   set-point speed and acceleration above the gait profile's peaks
#   (2.4 rad/s, 11 rad/s^2). Co-contraction 150 kPa, floor 30 kPa.
# Reference: the gait-like knee profile of pma_epsmc.control.reference.KneeGait, 5-60 deg,
#   2.5 s cycle (Winter 2009 / Perry & Burnfield 2010 curve).
/**/sim:
  ros__parameters:
    joint_name: knee
    pair:
      enabled: true
      dt: 0.001
      substeps: 10
      seed: 0
      joint:
        radius: 0.02
        q0: 0.567
        x_pre: 0.006
        mass: 4.575
        l_com: 0.261
        inertia: 0.457
        g: 9.81
        damping: 0.0
        q_init: 0.567
      agonist:
        mass: 0.3
        load: 0.0
      antagonist:
        mass: 0.3
        load: 0.0
      valve:
        p_min: 5000.0
        p_max: 500000.0
        tau: 0.04
        dead_time: 0.005
      sensor:
        range_m: 6.283185307179586
        adc_bits: 14
        noise_std: 0.0
        offset: 1.0
# Driver: both valves (pressure_command/agonist, pressure_command/antagonist), the angle on
#   joint_state through the pulley (the board's sensor reads the arc radius * q on the GA-75's
#   calibration, sensor.* defaults).
/**/driver:
  ros__parameters:
    joint_name: knee
    autostart: true
    joint:
      kind: revolute
      radius: 0.02
    pair:
      enabled: true
/**/controller:
  ros__parameters:
    joint_name: knee
    joint:
      kind: revolute
      radius: 0.02
    pair:
      enabled: true
      p_floor: 30000.0
      p_max: 500000.0
      p0: 150000.0
      p0_rate: 100000.0
    safety:
      x_min: 0.06
      x_max: 1.08
      limit_margin: 0.03
      y_min: -0.2
      y_max: 1.5
      v_max: 4.0
      a_max: 40.0
    model:
      M: 621.9928798923082
      K0: 41821.2259008786
      K1: -0.023617466281067586
      F0: 5735.804486536248
      F1: 0.0025
      B0i: 717.7809065219938
      B1i: 0.002906297843792347
      B0d: 3803.9050187419944
      B1d: -0.0074622372060191905
      g: 9.81
    epsmc:
      H: 22.3485
      I: 124.863
      Kp: 8279.34
      Gamma: 0.0625271
      m_p: 0.276412
      b_min: 1.0e-09
      sgn_mode: implicit
      anti_windup: conditional
      disturbance: none
      eso_bandwidth_hz: 3.0
      eso_hold: anti_windup
      eso_rest_speed: 0.002
/**/reference:
  ros__parameters:
    kind: knee_gait
    knee_gait:
      low: 0.0873
      high: 1.0472
      period: 2.5
