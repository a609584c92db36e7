"""
Every backend drives an antagonistic pair's two valves; one-valve devices and frames unchanged.

The serial protocol's two-valve board (the emulated firmware, in lockstep with
the host through a fake port), comedi and NI-DAQmx through the fakes at their
library boundaries (test_driver_backends.py's).  No ROS.
"""

import pytest
import serial
from test_driver_backends import fake_nidaqmx, FakeLibcomedi, SlowHostPort
from test_driver_protocol import Host

from pma_epsmc.driver import protocol as P
from pma_epsmc.driver.backend import BackendError
from pma_epsmc.driver.comedi import ComediBackend, ComediParams
from pma_epsmc.driver.emulator import (
    DAC,
    Event,
    Firmware,
    PairBoardRig,
    read_record,
    VENT_CODE,
    vented_at,
)
from pma_epsmc.driver.nidaqmx_backend import NidaqmxBackend, NidaqmxParams
from pma_epsmc.driver.serial_backend import BoardTimeout, SerialBackend, SerialParams
from pma_epsmc.sim.pair import SimPair
from pma_epsmc.sim.rig import SimRig

PERIOD = 1e-3


# --- the protocol and the firmware ------------------------------------------------------


def test_a_one_valve_boards_info_and_sample_read_as_one_valve():
    info = P.Info(1, 16, 12, 0, 5_000_000, 0, 5_000_000, 1000, 100, 2)
    sample = P.Sample(10, 2000, 7, 1, 3, 0, 99)
    short_info, short_sample = P.pack(info, one_valve=True), P.pack(sample, one_valve=True)
    assert (len(short_info), len(short_sample)) == (25, 12)  # the one-valve frames' sizes
    assert P.unpack(P.Info, short_info).valves == 1
    assert P.unpack(P.Sample, short_sample) == sample._replace(dac2=0)


def test_two_valve_info_and_sample_round_trip():
    info = P.Info(1, 16, 12, 0, 5_000_000, 0, 5_000_000, 1000, 100, 2)
    sample = P.Sample(10, 2000, 7, 1, 3, 0, 99)
    assert P.unpack(P.Info, P.pack(info)) == info
    assert P.unpack(P.Sample, P.pack(sample)) == sample


def test_one_valve_firmware_sends_the_one_valve_frames():
    b = Host(valves=1)
    (info,) = b.send(P.Type.HELLO)
    (sample,) = b.decoder.feed(b.fw.tick(PERIOD))
    assert (len(info.payload), len(sample.payload)) == (25, 12)


def test_two_valve_board_says_two_valves():
    (info,) = Host(valves=2).send(P.Type.HELLO)
    assert P.unpack(P.Info, info.payload).valves == 2


def test_a_command_of_two_codes_sets_both_valves():
    b = Host(valves=2)
    b.send(P.Type.ARM, P.pack_u16(100))
    b.send(P.Type.COMMAND, P.pack_codes([2000, 1500]))
    s = b.tick()
    assert (s.dac, s.dac2) == (2000, 1500)
    assert b.fw.rig.pair.p_command == pytest.approx(
        (b.fw.pressure(2000), b.fw.pressure(1500)), abs=1.0e3
    )


def test_a_one_code_command_on_a_two_valve_board_vents_the_second():
    b = Host(valves=2)
    b.send(P.Type.ARM, P.pack_u16(100))
    b.send(P.Type.COMMAND, P.pack_codes([2000, 1500]))
    b.send(P.Type.COMMAND, P.pack_u16(1800))  # a one-valve host
    s = b.tick()
    assert (s.dac, s.dac2) == (1800, VENT_CODE)


def test_two_codes_to_a_one_valve_board_are_refused():
    b = Host(valves=1)
    b.send(P.Type.ARM, P.pack_u16(100))
    (nak,) = b.send(P.Type.COMMAND, P.pack_codes([2000, 1500]))
    assert P.unpack(P.Nak, nak.payload).reason == P.NakReason.BAD_LENGTH
    assert b.fw.code == VENT_CODE


@pytest.mark.parametrize("cause", ["vent", "hello", "timeout", "power off"])
def test_every_vent_of_the_board_vents_both_valves(cause):
    b = Host(20, valves=2)
    b.send(P.Type.ARM, P.pack_u16(20))
    b.send(P.Type.COMMAND, P.pack_codes([2000, 1500]))
    b.tick()
    if cause == "vent":
        b.send(P.Type.VENT)
    elif cause == "hello":
        b.send(P.Type.HELLO)
    elif cause == "timeout":
        for _ in range(25):  # 25 periods of silence: past the 20 ms granted
            b.tick()
    else:
        b.fw.power_off(b.t)
    assert b.fw.codes == [VENT_CODE, VENT_CODE]
    s = b.tick()
    assert (s.dac, s.dac2) == (VENT_CODE, VENT_CODE) and not s.flags & P.Flag.ARMED


def test_the_pair_boards_sensor_reads_the_arc_length_on_the_pulley():
    b = Host(valves=2)
    s = b.tick()
    pair = b.fw.rig.pair
    arc = pair.params.joint.radius * pair.q
    assert s.adc * 5.0 / 0xFFFF == pytest.approx(0.5 + arc / 0.03, abs=1e-3)


def test_a_record_of_two_valves_reads_back_and_is_vented_only_when_both_are(tmp_path):
    path = tmp_path / "valve.csv"
    path.write_text("1.0,dac,2000 0,100.0 5000.0,\n2.0,dac,0 1500,5000.0 90.0,x, y\n"
                    "3.0,dac,0 0,5000.0 5000.0,\n")
    events = read_record(path)
    assert events[1] == Event(2.0, "dac", 0, 5000.0, "x, y", (0, 1500), (5000.0, 90.0))
    assert (vented_at(events[:2], 0.0), vented_at(events, 0.0)) == (None, 3.0)


# --- the serial backend on the two-valve board --------------------------------------------


class PairBoardPort(SlowHostPort):
    """
    FAKE pyserial port on the emulated two-valve :class:`Firmware`, in lockstep.

    test_driver_backends.py's :class:`SlowHostPort` (each read runs the board one
    period on the host's clock, ``now``) on the pair's board.
    """

    valves = 2
    last: "PairBoardPort"

    def __init__(self, *args, **kwargs):
        super().__init__()
        type(self).last = self
        rig = PairBoardRig(SimPair()) if self.valves == 2 else SimRig()
        self.fw = Firmware(rig, timeout_ms=100, valves=self.valves)


class OneValveBoardPort(PairBoardPort):
    """:class:`PairBoardPort` on the one-valve firmware (the one-valve frames)."""

    valves = 1


def serial_on(monkeypatch, port_cls=PairBoardPort):
    monkeypatch.setattr(serial, "Serial", port_cls)
    backend = SerialBackend(SerialParams(), clock=lambda: port_cls.last.now)
    backend.open()
    backend.enable()
    backend.read_position_voltage()
    return backend, port_cls.last


def test_serial_backend_learns_two_valves_from_the_board(monkeypatch):
    backend, _ = serial_on(monkeypatch)
    assert backend.valve_channels == 2


def test_serial_backend_on_a_one_valve_board_has_one_valve(monkeypatch):
    backend, port = serial_on(monkeypatch, OneValveBoardPort)
    backend.write_valve_voltage(1.0)
    backend.read_position_voltage()
    assert backend.valve_channels == 1 and port.fw.code == backend.dac.code(1.0)


def test_serial_backend_writes_both_valves_in_one_command(monkeypatch):
    backend, port = serial_on(monkeypatch)
    backend.write_valve_voltages([2.0, 1.25])
    backend.read_position_voltage()
    assert port.fw.codes == [backend.dac.code(2.0), backend.dac.code(1.25)]


def test_serial_backend_vent_vents_both_valves(monkeypatch):
    backend, port = serial_on(monkeypatch)
    backend.write_valve_voltages([2.0, 1.25])
    backend.vent()
    assert port.fw.codes == [VENT_CODE, VENT_CODE] and not port.fw.armed


def test_serial_backend_refuses_one_voltage_per_pair(monkeypatch):
    backend, _ = serial_on(monkeypatch)
    with pytest.raises(BackendError, match="1 valve voltages for 2"):
        backend.write_valve_voltages([2.0])


def test_the_pair_boards_own_timeout_vents_both_and_is_a_self_vent(monkeypatch):
    backend, port = serial_on(monkeypatch)
    backend.write_valve_voltages([2.0, 1.25])
    for _ in range(150):  # the host silent for 150 board periods: past the 100 ms timeout
        port.now += PERIOD
        port.waiting += port.fw.tick(port.now)
    with pytest.raises(BoardTimeout):
        backend.read_position_voltage()
    assert port.fw.codes == [VENT_CODE, VENT_CODE]


# --- comedi and NI-DAQmx: a second AO channel -------------------------------------------


class ChannelLibcomedi(FakeLibcomedi):
    """FAKE libcomedi that also records the AO channel of each write."""

    def __init__(self):
        super().__init__()
        self.ao = []

    def comedi_data_write(self, handle, subd, chan, rng, aref, data):
        self.ao.append((chan, data))
        return super().comedi_data_write(handle, subd, chan, rng, aref, data)


def comedi_pair(ao_channel2=1):
    lib = ChannelLibcomedi()
    backend = ComediBackend(ComediParams(ao_channel2=ao_channel2), lib=lib)
    backend.open()
    return lib, backend


def test_comedi_with_a_second_channel_drives_two_valves():
    lib, backend = comedi_pair()
    backend.write_valve_voltages([2.0, 1.0])
    dac = backend.dac
    assert backend.valve_channels == 2
    assert [(c, dac.volts(d)) for c, d in lib.ao[-2:]] == [
        (0, pytest.approx(2.0, abs=dac.lsb)), (1, pytest.approx(1.0, abs=dac.lsb))]


def test_comedi_pair_opens_and_vents_both_channels():
    lib, backend = comedi_pair()
    opened = sorted(c for c, _ in lib.ao)
    backend.write_valve_voltages([2.0, 1.0])
    backend.vent()
    assert opened == [0, 1]
    assert {c: abs(backend.dac.volts(d)) <= backend.dac.lsb for c, d in lib.ao[-2:]} == {
        0: True, 1: True}


def test_comedi_pair_vents_the_second_channel_when_the_first_fails():
    lib, backend = comedi_pair()
    backend.write_valve_voltages([2.0, 1.0])
    write = lib.comedi_data_write

    def fail_on_channel_0(handle, subd, chan, rng, aref, data):
        return -1 if chan == 0 else write(handle, subd, chan, rng, aref, data)

    lib.comedi_data_write = fail_on_channel_0
    with pytest.raises(BackendError):
        backend.vent()
    chan, data = lib.ao[-1]
    assert chan == 1 and abs(backend.dac.volts(data)) <= backend.dac.lsb


def test_comedi_one_valve_write_vents_the_second_channel():
    lib, backend = comedi_pair()
    backend.write_valve_voltages([2.0, 1.0])
    backend.write_valve_voltage(3.0)
    (c0, d0), (c1, d1) = lib.ao[-2:]
    assert (c0, c1) == (0, 1) and backend.dac.volts(d0) > 2.9 and backend.dac.volts(d1) < 0.01


def test_comedi_without_a_second_channel_drives_one_valve():
    _, backend = comedi_pair(ao_channel2=-1)
    assert backend.valve_channels == 1
    with pytest.raises(BackendError, match="2 valve voltages for 1"):
        backend.write_valve_voltages([1.0, 1.0])


def test_comedi_second_channel_equal_to_the_first_is_refused():
    with pytest.raises(ValueError, match="ao_channel2"):
        ComediBackend(ComediParams(ao_channel2=0), lib=ChannelLibcomedi())


def test_nidaqmx_second_channel_joins_the_output_task_and_writes_both_at_once():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(ao_channel2="Dev1/ao1"), module=module)
    backend.open()
    backend.write_valve_voltages([2.0, 1.0])
    assert (log.ao[0], backend.valve_channels) == ("Dev1/ao1", 2)  # the last channel added
    (v0, v1) = log.ao_written[-1]
    assert 0 <= 2.0 - v0 < backend.dac.lsb and 0 <= 1.0 - v1 < backend.dac.lsb


def test_nidaqmx_pair_opens_and_vents_both():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(ao_channel2="Dev1/ao1"), module=module)
    backend.open()
    opened = log.ao_written[-1]
    backend.write_valve_voltages([2.0, 1.0])
    backend.vent()
    lsb = backend.dac.lsb
    assert opened == log.ao_written[-1] == [pytest.approx(0.0, abs=lsb)] * 2


def test_nidaqmx_one_valve_write_vents_the_second_channel():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(ao_channel2="Dev1/ao1"), module=module)
    backend.open()
    backend.write_valve_voltage(2.0)
    assert log.ao_written[-1][1] == pytest.approx(0.0, abs=backend.dac.lsb)


def test_nidaqmx_without_a_second_channel_writes_one_value():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(), module=module)
    backend.open()
    backend.write_valve_voltages([2.0])
    assert backend.valve_channels == 1 and isinstance(log.ao_written[-1], float)


def test_a_dac_code_above_the_range_is_capped_on_both_valves():
    b = Host(valves=2)
    b.send(P.Type.ARM, P.pack_u16(100))
    b.send(P.Type.COMMAND, P.pack_codes([0xFFFF, 0xFFFF]))
    b.tick()  # a command is applied at the board's next period
    assert b.fw.codes == [DAC.maxcode, DAC.maxcode]
