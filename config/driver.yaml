# Driver node parameters: the documented defaults of pma_epsmc.driver.config.DriverParams
# (test_driver_docs.py checks that this file and the code agree, key by key).
# Load with: ros2 run pma_epsmc driver --ros-args --params-file config/driver.yaml
# Every key is described by `ros2 param describe /driver <name>`; wiring and calibration:
# docs/wiring.md.  backend: emulated (the serial rig's emulator, started by the driver),
# serial, comedi (NI PCI-6025E), nidaqmx.  Only the chosen backend's group is used.
/**/driver:
  ros__parameters:
    backend: emulated  # DAQ backend
    period: 0.001  # sample period where the backend has no hardware clock [s]
    command_timeout: 0.05  # no fresh pressure_command for this long vents the valve [s]
    autostart: false  # configure and activate at start (for plain ros2 run)
    zero_file: ~/.local/state/pma_epsmc/driver_zero.yaml  # ~/zero persists the offset here
    zero_samples: 200  # samples ~/zero averages
    joint_name: muscle  # joint name in joint_state
    diagnostics_period: 0.5  # period of the /diagnostics status [s]
    joint:  # the transmission: joint_state in joint units (docs/ros-interface.md, Units)
      kind: prismatic  # prismatic (m) or revolute (rad, pulley of radius or lever_c*)
      radius: 0.02  # revolute: pulley radius (or lever arm) the muscle pulls on [m]
      direction: 1  # +1: contraction moves the joint positive; -1: negative
      offset: 0.0  # contraction at joint position 0 [m]
      lever_c1: 0.0  # revolute lever: linear coefficient; all zero: the pulley [rad/m]
      lever_c2: 0.0  # revolute lever: quadratic coefficient [rad/m^2]
      lever_c3: 0.0  # revolute lever: cubic coefficient [rad/m^3]
      stroke: 0.2  # lever: largest |contraction - offset| it is valid for [m]
    valve:
      p_lo: 5000.0  # valve output at the lowest command voltage [Pa]
      p_hi: 500000.0  # valve output at the highest command voltage [Pa]
      v_lo: 0.0  # lowest command voltage (also the vent voltage) [V]
      v_hi: 5.0  # highest command voltage [V]
    limits:
      p_min: 5000.0  # lowest pressure written while enabled [Pa]
      p_max: 500000.0  # highest pressure ever written [Pa]
      max_rate: 20000000.0  # largest rate of change of the written pressure [Pa/s]
    sensor:
      gain: 0.03  # position per sensor volt (150 mm over 5 V; sign = mounting) [m/V]
      offset: 0.5  # sensor voltage at x = 0, fully deflated; ~/zero sets it [V]
    checks:
      v_rail_lo: 0.02  # readings at or below this are a rail (open wire, short) [V]
      v_rail_hi: 4.98  # readings at or above this are a rail (open wire, short) [V]
      x_min: -0.012  # lowest plausible position [m]
      x_max: 0.07  # highest plausible position [m]
      stuck_time: 0.5  # a reading unchanged this long while the pressure moves is stuck [s]
      stuck_dp: 100000.0  # pressure change that must move a healthy sensor [Pa]
    serial:
      port: /dev/ttyACM0  # serial device of the rig's board
      baudrate: 921600  # UART speed (USB CDC boards ignore it) [Bd]
      firmware_timeout: 0.1  # the board vents by itself after this long without a valid frame [s]
      sample_timeout: 0.05  # no sample from the board for this long is a fault [s]
      max_link_errors: 5  # bad frames (either direction) tolerated within one second
      max_ack_lag: 50  # host frames the board may fall behind in acknowledging
      open_timeout: 1.0  # time the board has to answer HELLO [s]
    emulated:
      rig_file: ''  # rig parameter file for the emulator (empty: pma-bench-v1)
      record: ''  # CSV record of what reached the emulated valve (empty: none)
      pair_file: ''  # pair.enabled: the pair of the two-valve emulator (empty: the knee)
    comedi:
      device: /dev/comedi0  # comedi device file
      ai_subdevice: 0  # analog input subdevice
      ai_channel: 0  # sensor input channel (GA-75 wiper)
      ai_range: 1  # input range index (PCI-6025E: 1 = +-5 V)
      ai_aref: ground  # input reference (ground = RSE)
      ao_subdevice: 1  # analog output subdevice
      ao_channel: 0  # valve output channel (ITV1030 input)
      ao_channel2: -1  # a pair's second valve (antagonist) channel; -1: none
      ao_range: 0  # output range index (PCI-6025E: 0 = +-10 V)
    nidaqmx:
      ai_channel: Dev1/ai0  # sensor input (physical channel)
      ai_min: 0.0  # lowest expected sensor voltage [V]
      ai_max: 5.0  # highest expected sensor voltage [V]
      terminal: RSE  # input terminal configuration
      ao_channel: Dev1/ao0  # valve output (physical channel)
      ao_channel2: ''  # a pair's second valve (antagonist), e.g. Dev1/ao1; empty: none
      ao_min: 0.0  # lowest valve voltage [V]
      ao_max: 5.0  # highest valve voltage [V]
      hw_timed: false  # hardware-timed single point input (board paces the loop)
    pair:
      enabled: false  # antagonistic pair: two valve channels (needs a two-output backend)
