# Driver node parameters: the documented defaults (pma_epsmc.driver.config.DriverParams).
# Load with: ros2 run pma_epsmc driver --ros-args --params-file config/driver.yaml
# Every key is described by `ros2 param describe /driver <name>` and in docs/wiring.md.
# backend: emulated (the serial rig's emulator, started by the driver), serial, comedi, nidaqmx.
# Only the group of the chosen backend is used; the others keep their defaults.
/**/driver:
  ros__parameters:
    backend: emulated
    period: 0.001
    command_timeout: 0.05
    autostart: false
    zero_file: ~/.local/state/pma_epsmc/driver_zero.yaml
    zero_samples: 200
    joint_name: pma
    diagnostics_period: 0.5
    valve:
      p_lo: 5000.0
      p_hi: 500000.0
      v_lo: 0.0
      v_hi: 5.0
    limits:
      p_min: 5000.0
      p_max: 500000.0
      max_rate: 20000000.0
    sensor:
      gain: 0.03
      offset: 0.0
    checks:
      v_rail_lo: 0.02
      v_rail_hi: 4.98
      x_min: -0.005
      x_max: 0.07
      stuck_time: 0.5
      stuck_dp: 100000.0
    serial:
      port: /dev/ttyACM0
      baudrate: 921600
      firmware_timeout: 0.1
      sample_timeout: 0.02
      max_link_errors: 5
      max_ack_lag: 50
      open_timeout: 1.0
    emulated:
      rig_file: ''
      record: ''
    comedi:
      device: /dev/comedi0
      ai_subdevice: 0
      ai_channel: 0
      ai_range: 1
      ai_aref: ground
      ao_subdevice: 1
      ao_channel: 0
      ao_range: 0
    nidaqmx:
      ai_channel: Dev1/ai0
      ai_min: 0.0
      ai_max: 5.0
      terminal: RSE
      ao_channel: Dev1/ao0
      ao_min: 0.0
      ao_max: 5.0
      hw_timed: false
