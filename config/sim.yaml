# Documented defaults of the sim node, generated from its declarations by
# `python -m pma_epsmc.nodes.defaults` (test/test_node_config.py checks it).
# Load with: ros2 run pma_epsmc sim --ros-args --params-file config/sim.yaml
# The rig (plant.kind, plant.*, valve.*, sensor.*, dt, seed) comes from rig_file
# (default config/rig_nominal.yaml, itself a loadable sim parameter file).
/**/sim:
  ros__parameters:
    rig_file: ''
    lockstep: false
    joint_name: muscle
    resend_period: 0.1
    external_force: 0.0
    hold: false
    patient_torque: 0.0
    diagnostics_period: 1.0
    joint:
      kind: prismatic
      radius: 0.02
      direction: 1
      offset: 0.0
      lever_c1: 0.0
      lever_c2: 0.0
      lever_c3: 0.0
      stroke: 0.2
    pair:
      enabled: false
