"""
DAQ backends: the real missing-library, -package and -device errors.

And the data paths at each library's boundary, against fakes named as such.
"""

import ctypes
import ctypes.util
import errno
import importlib.util
import os
import tty
import types

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest
import serial

from pma_epsmc.driver import protocol as P
from pma_epsmc.driver.backend import BackendError, BackendUnavailable, SelfVented
from pma_epsmc.driver.chain import ValveLimits, ValveScale
from pma_epsmc.driver.comedi import ComediBackend, ComediParams, ComediRange, load_library
from pma_epsmc.driver.config import DriverParams, make_backend
from pma_epsmc.driver.emulator import EmulatedBackend, Firmware, VENT_CODE
from pma_epsmc.driver.nidaqmx_backend import NidaqmxBackend, NidaqmxParams
from pma_epsmc.driver.serial_backend import SerialBackend, SerialParams
from pma_epsmc.sim.rig import SimRig

HAVE_LIBCOMEDI = ctypes.util.find_library("comedi") is not None
HAVE_NIDAQMX = importlib.util.find_spec("nidaqmx") is not None
NO_LIBCOMEDI = "libcomedi0 is not installed (Debian: apt-get install libcomedi0)"
#: A device file no machine has: libcomedi's own open fails on it.
ABSENT_DEVICE = "/dev/comedi97"


# --- comedi: the real library -----------------------------------------------------------


def test_comedi_missing_library_is_a_clear_error():
    with pytest.raises(BackendUnavailable, match="libcomedi0"):
        load_library("libcomedi-not-installed.so.0")


@pytest.mark.skipif(HAVE_LIBCOMEDI, reason="libcomedi is installed here")
def test_comedi_backend_without_libcomedi_is_unavailable():
    with pytest.raises(BackendUnavailable, match="apt install libcomedi0"):
        ComediBackend(ComediParams()).open()


@pytest.mark.skipif(not HAVE_LIBCOMEDI, reason=NO_LIBCOMEDI)
def test_comedi_real_library_binds_every_call():
    lib = load_library()
    assert lib.comedi_strerror(errno.ENOENT).decode() == os.strerror(errno.ENOENT)


@pytest.mark.skipif(not HAVE_LIBCOMEDI, reason=NO_LIBCOMEDI)
@pytest.mark.skipif(os.path.exists(ABSENT_DEVICE), reason=f"{ABSENT_DEVICE} exists here")
def test_comedi_missing_device_is_a_clear_error_from_the_real_library():
    backend = ComediBackend(ComediParams(device=ABSENT_DEVICE))
    with pytest.raises(BackendUnavailable) as raised:
        backend.open()
    message = str(raised.value)
    assert f"comedi_open({ABSENT_DEVICE})" in message
    assert os.strerror(errno.ENOENT) in message and "modprobe ni_pcimio" in message
    with pytest.raises(BackendError, match="not open"):
        backend.write_valve_voltage(0.0)


# --- comedi: data path against a fake at the library boundary ---------------------------


class FakeLibcomedi:
    """
    FAKE libcomedi: the bound functions over an AI value and an AO register in memory.

    PCI-6025E shapes: AI subdevice 0 (12 bit, range 1 = +-5 V), AO subdevice 1
    (12 bit, range 0 = +-10 V).  Only the call signatures the binding uses.
    """

    RANGES = {(0, 1): (-5.0, 5.0), (1, 0): (-10.0, 10.0)}

    def __init__(self):
        self.ai_raw = 2048
        self.ao_writes = []
        self.fail_reads = False
        self.closed = False
        self._ranges = {}

    def comedi_open(self, path):
        return 1234 if path == b"/dev/comedi0" else None

    def comedi_close(self, handle):
        self.closed = True
        return 0

    def comedi_errno(self):
        return 5

    def comedi_strerror(self, code):
        return b"fake I/O error"

    def comedi_get_maxdata(self, handle, subd, chan):
        return 4095

    def comedi_get_range(self, handle, subd, chan, rng):
        if (subd, rng) not in self.RANGES:
            return None
        lo, hi = self.RANGES[(subd, rng)]
        return self._ranges.setdefault((subd, rng), ctypes.pointer(ComediRange(lo, hi, 0)))

    def comedi_data_read(self, handle, subd, chan, rng, aref, ptr):
        if self.fail_reads:
            return -1
        ptr.contents.value = self.ai_raw
        return 1

    def comedi_data_write(self, handle, subd, chan, rng, aref, data):
        self.ao_writes.append(data)
        return 1

    def comedi_to_phys(self, data, rng, maxdata):
        r = rng.contents
        return r.min + (r.max - r.min) * data / maxdata

    def comedi_from_phys(self, volts, rng, maxdata):
        r = rng.contents
        return int(round((volts - r.min) / (r.max - r.min) * maxdata))


@pytest.fixture
def fake_comedi():
    lib = FakeLibcomedi()
    backend = ComediBackend(ComediParams(), vent_volts=0.0, lib=lib)
    backend.open()
    return lib, backend


def test_comedi_reads_volts_through_to_phys(fake_comedi):
    lib, backend = fake_comedi
    lib.ai_raw = 3071
    assert backend.read_position_voltage() == pytest.approx(-5.0 + 10.0 * 3071 / 4095)


class FakeLibcomediRealConversions(FakeLibcomedi):
    """FAKE device calls, but libcomedi's REAL comedi_from_phys/comedi_to_phys."""

    def __init__(self):
        super().__init__()
        real = load_library()
        self.comedi_from_phys = real.comedi_from_phys
        self.comedi_to_phys = real.comedi_to_phys


@pytest.mark.skipif(not HAVE_LIBCOMEDI, reason=NO_LIBCOMEDI)
@settings(max_examples=300, deadline=None)
@given(volts=st.floats(-10.0, 10.0))
def test_comedi_write_never_rounds_the_valve_up_with_the_real_conversion(volts):
    lib = FakeLibcomediRealConversions()
    backend = ComediBackend(ComediParams(), lib=lib)
    backend.open()
    backend.write_valve_voltage(volts)
    written = backend.dac.volts(lib.ao_writes[-1])
    assert volts - backend.dac.lsb - 1e-12 <= written <= volts + 1e-12


def test_comedi_write_never_rounds_the_valve_up(fake_comedi):
    lib, backend = fake_comedi
    backend.write_valve_voltage(2.5)
    assert backend.dac.volts(lib.ao_writes[-1]) <= 2.5


def test_comedi_dac_is_the_ao_range(fake_comedi):
    _, backend = fake_comedi
    assert backend.dac.lsb == pytest.approx(20.0 / 4095)


def test_comedi_open_vents(fake_comedi):
    lib, backend = fake_comedi
    assert backend.dac.volts(lib.ao_writes[0]) == pytest.approx(0.0, abs=backend.dac.lsb)


def test_comedi_close_vents_and_closes(fake_comedi):
    lib, backend = fake_comedi
    backend.write_valve_voltage(4.0)
    backend.close()
    assert lib.closed and abs(backend.dac.volts(lib.ao_writes[-1])) <= backend.dac.lsb


def test_comedi_read_failure_is_a_backend_error(fake_comedi):
    lib, backend = fake_comedi
    lib.fail_reads = True
    with pytest.raises(BackendError, match="fake I/O error"):
        backend.read_position_voltage()


def test_comedi_device_that_will_not_open_is_unavailable():
    with pytest.raises(BackendUnavailable, match="comedi_open"):
        ComediBackend(ComediParams(device="/dev/comedi3"), lib=FakeLibcomedi()).open()


def test_comedi_missing_range_is_an_error():
    with pytest.raises(BackendError, match="no range"):
        ComediBackend(ComediParams(ai_range=3), lib=FakeLibcomedi()).open()


# --- nidaqmx: real package, and a fake at its API boundary -----------------------------


@pytest.mark.skipif(HAVE_NIDAQMX, reason="nidaqmx is installed here")
def test_nidaqmx_missing_package_is_a_clear_error():
    with pytest.raises(BackendUnavailable, match="pip install"):
        NidaqmxBackend(NidaqmxParams()).open()


class FakeNidaqmxError(Exception):
    """FAKE ``nidaqmx.errors.Error``."""


def fake_nidaqmx(driver_installed=True):
    """FAKE ``nidaqmx`` module: Task, channels, constants and errors as the backend uses them."""
    log = types.SimpleNamespace(ai_value=1.25, ao_written=[], timing=[], late=False, fail=False)

    class Channels:
        def add_ai_voltage_chan(self, name, min_val, max_val, terminal_config):
            log.ai = (name, min_val, max_val, terminal_config)

        def add_ao_voltage_chan(self, name, min_val, max_val):
            log.ao = (name, min_val, max_val)
            return types.SimpleNamespace(
                ao_resolution=16.0, ao_dac_rng_low=-10.0, ao_dac_rng_high=10.0
            )

    class Task:
        def __init__(self):
            if not driver_installed:
                raise FakeNidaqmxError("NI-DAQmx driver not found (FAKE)")
            self.ai_channels = self.ao_channels = Channels()
            self.timing = types.SimpleNamespace(
                cfg_samp_clk_timing=lambda rate, sample_mode: log.timing.append(rate)
            )

        def start(self):
            pass

        def read(self):
            if log.fail:
                raise FakeNidaqmxError("-200279 FAKE: samples no longer available")
            return log.ai_value

        def write(self, value):
            log.ao_written.append(value)

        def wait_for_next_sample_clock(self):
            return log.late

        def close(self):
            pass

    constants = types.SimpleNamespace(
        TerminalConfiguration=types.SimpleNamespace(RSE="RSE", NRSE="NRSE", DIFF="DIFF",
                                                    DEFAULT="DEFAULT"),
        AcquisitionType=types.SimpleNamespace(HW_TIMED_SINGLE_POINT="HWTSP"),
    )
    module = types.SimpleNamespace(
        Task=Task, constants=constants, errors=types.SimpleNamespace(Error=FakeNidaqmxError)
    )
    return module, log


def test_nidaqmx_reads_the_ai_channel():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(), module=module)
    backend.open()
    assert backend.read_position_voltage() == 1.25


def test_nidaqmx_writes_a_dac_code_not_above_the_request():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(), module=module)
    backend.open()
    backend.write_valve_voltage(2.0)
    assert log.ao_written[-1] <= 2.0 and 2.0 - log.ao_written[-1] < backend.dac.lsb


def test_nidaqmx_open_vents():
    module, log = fake_nidaqmx()
    NidaqmxBackend(NidaqmxParams(), module=module).open()
    assert log.ao_written == [pytest.approx(0.0, abs=20.0 / 65535)]


def test_nidaqmx_hw_timed_configures_the_sample_clock_and_paces():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(hw_timed=True), period=0.002, module=module)
    backend.open()
    assert (log.timing, backend.paced) == ([500.0], True)


def test_nidaqmx_without_the_driver_is_unavailable():
    module, _ = fake_nidaqmx(driver_installed=False)
    with pytest.raises(BackendUnavailable, match="driver not found"):
        NidaqmxBackend(NidaqmxParams(), module=module).open()


def test_nidaqmx_read_error_is_a_backend_error():
    module, log = fake_nidaqmx()
    backend = NidaqmxBackend(NidaqmxParams(), module=module)
    backend.open()
    log.fail = True
    with pytest.raises(BackendError, match="-200279"):
        backend.read_position_voltage()


# --- serial: real ports ---------------------------------------------------------------


def test_serial_missing_port_is_a_clear_error():
    with pytest.raises(BackendUnavailable, match="/dev/ttyPMA-none"):
        SerialBackend(SerialParams(port="/dev/ttyPMA-none")).open()


def test_serial_port_that_never_answers_is_unavailable():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with pytest.raises(BackendUnavailable, match="no answer to HELLO"):
            SerialBackend(SerialParams(open_timeout=0.1), port=os.ttyname(slave)).open()
    finally:
        os.close(master)
        os.close(slave)


class SlowHostPort:
    """
    Fake pyserial port (named as such) on the emulated :class:`Firmware`.

    The board's clock advances one period per read: the host is slower than
    the board, so a new sample is always waiting when a read returns (a
    start-up stall of the driver process).  Gives up after ``MAX_READS``.
    """

    MAX_READS = 1000
    last: "SlowHostPort"

    def __init__(self, *args, **kwargs):
        SlowHostPort.last = self
        self.fw = Firmware(SimRig(), timeout_ms=100)
        self.now = 0.0
        self.reads = 0
        self.waiting = b""

    @property
    def in_waiting(self):
        return len(self.waiting)

    def reset_input_buffer(self):
        self.waiting = b""

    def write(self, data):
        self.waiting += self.fw.receive(data, self.now)

    def read(self, size):
        self.reads += 1
        if self.reads > self.MAX_READS:
            raise OSError("the host never stopped reading")
        out, self.now = self.waiting, self.now + 1e-3
        self.waiting = self.fw.tick(self.now)
        return out

    def close(self):
        pass


def test_serial_host_slower_than_the_board_answers_every_sample(monkeypatch):
    monkeypatch.setattr(serial, "Serial", SlowHostPort)
    backend = SerialBackend(SerialParams(firmware_timeout=0.1))
    backend.open()
    backend.enable()
    for _ in range(300):  # 300 board periods, three firmware timeouts
        backend.read_position_voltage()
        backend.write_valve_voltage(1.0)
    fw = SlowHostPort.last.fw
    assert fw.armed and not fw.timed_out
    assert fw.code == backend.dac.code(1.0)


class StallingHostPort(SlowHostPort):
    """:class:`SlowHostPort` whose host can fall silent while the board runs on."""

    def stall(self, seconds):
        """Run the board ``seconds`` with no host frame; its samples wait in the buffer."""
        end = self.now + seconds
        while self.now < end:
            self.now += 1e-3
            self.waiting += self.fw.tick(self.now)


def stalled_serial_backend(monkeypatch):
    """Return a serial backend, armed, after a host stall of twice the firmware timeout."""
    monkeypatch.setattr(serial, "Serial", StallingHostPort)
    backend = SerialBackend(
        SerialParams(firmware_timeout=0.1), clock=lambda: StallingHostPort.last.now
    )
    backend.open()
    port = StallingHostPort.last
    backend.enable()
    for _ in range(10):
        backend.read_position_voltage()
        backend.write_valve_voltage(1.0)
    port.stall(0.2)
    return backend, port


def test_serial_board_venting_on_its_own_timeout_is_a_self_vent(monkeypatch):
    backend, port = stalled_serial_backend(monkeypatch)
    with pytest.raises(SelfVented, match="own command timeout"):
        backend.read_position_voltage()
    assert port.fw.timed_out and port.fw.code == VENT_CODE


def test_serial_enable_after_a_self_vent_re_arms_the_board(monkeypatch):
    backend, port = stalled_serial_backend(monkeypatch)
    with pytest.raises(SelfVented):
        backend.read_position_voltage()
    backend.enable()
    for _ in range(300):  # three firmware timeouts, driven
        backend.read_position_voltage()
        backend.write_valve_voltage(1.0)
    assert port.fw.armed and not port.fw.timed_out
    assert port.fw.code == backend.dac.code(1.0)


def slewed_serial_backend(monkeypatch, max_rate=2.0e7):
    """Return a serial backend at ``max_rate`` [Pa/s], open on a fake port, one sample read."""
    monkeypatch.setattr(serial, "Serial", SlowHostPort)
    backend = SerialBackend(SerialParams(), max_rate=max_rate, valve=ValveScale())
    backend.open()
    backend.read_position_voltage()  # takes the board's ACK of SLEW
    return backend, SlowHostPort.last.fw


def slew_pressure(fw, step):
    """Pressure change [Pa] of ``step`` DAC codes on the board ``fw``."""
    return fw.pressure(step) - fw.pressure(0)


def test_serial_open_sends_the_rate_limit_as_the_largest_step_per_board_period(monkeypatch):
    backend, fw = slewed_serial_backend(monkeypatch)
    per_period = 2.0e7 * fw.rig.params.dt  # 20 kPa per 1 ms period
    assert slew_pressure(fw, fw.max_step) <= per_period < slew_pressure(fw, fw.max_step + 1)
    assert backend.status()["board_slew"] == fw.max_step


def test_serial_slew_step_is_at_least_one_code(monkeypatch):
    backend, fw = slewed_serial_backend(monkeypatch, max_rate=1.0e3)  # 1 Pa per period
    assert fw.max_step == 1


def test_serial_live_tightening_of_the_rate_is_sent_to_the_board(monkeypatch):
    backend, fw = slewed_serial_backend(monkeypatch)
    before = fw.max_step
    backend.retune(DriverParams(limits=ValveLimits(max_rate=1.0e7)))
    assert fw.max_step == backend.slew_step() < before
    backend.read_position_voltage()
    assert backend.status()["board_slew"] == fw.max_step
    assert backend.status()["board_slew_refused"] is False and backend.warnings() == []


class OlderBoardPort(SlowHostPort):
    """:class:`SlowHostPort` on a board that predates SLEW: it answers NAK UNKNOWN_TYPE."""

    def write(self, data):
        (frame,) = P.Decoder().feed(data)
        if frame.type == P.Type.SLEW:
            self.waiting += self.fw.receive(P.encode(0x7F, frame.seq), self.now)
        else:
            super().write(data)


def test_serial_on_a_board_without_slew_keeps_driving_and_reports_no_board_slew(monkeypatch):
    monkeypatch.setattr(serial, "Serial", OlderBoardPort)
    backend = SerialBackend(SerialParams(), max_rate=2.0e7)
    backend.open()
    backend.enable()
    for _ in range(5):
        backend.read_position_voltage()
        backend.write_valve_voltage(1.0)
    assert backend.status()["board_slew"] == 0 and backend.status()["naks"] == 1
    assert OlderBoardPort.last.fw.armed


def test_serial_on_a_board_without_slew_warns_once_and_says_why_in_its_status(monkeypatch):
    monkeypatch.setattr(serial, "Serial", OlderBoardPort)
    backend = SerialBackend(SerialParams(), max_rate=2.0e7)
    backend.open()
    assert backend.warnings() == []  # the NAK comes with the first read
    backend.read_position_voltage()
    (warning,) = backend.warnings()
    assert "refused SLEW" in warning and "UNKNOWN_TYPE" in warning
    assert "limits.max_rate" in warning
    assert backend.status()["board_slew_refused"] is True
    backend.retune(DriverParams(limits=ValveLimits(max_rate=1.0e7)))  # a second SLEW, refused
    backend.read_position_voltage()
    assert backend.status()["naks"] == 2 and backend.warnings() == []


def test_serial_without_a_rate_sends_no_slew(monkeypatch):
    monkeypatch.setattr(serial, "Serial", SlowHostPort)
    SerialBackend(SerialParams()).open()
    assert SlowHostPort.last.fw.max_step is None


def test_serial_from_params_takes_the_driver_rate_limit():
    backend = SerialBackend.from_params(DriverParams(limits=ValveLimits(max_rate=1.0e7)))
    assert backend.max_rate == 1.0e7


def test_serial_retune_takes_the_live_link_tolerances():
    backend = SerialBackend(SerialParams())
    backend.retune(DriverParams(serial=SerialParams(sample_timeout=0.2, max_link_errors=7)))
    assert (backend.params.sample_timeout, backend.params.max_link_errors) == (0.2, 7)


@pytest.mark.parametrize(
    "name, cls",
    [("serial", SerialBackend), ("emulated", EmulatedBackend), ("comedi", ComediBackend),
     ("nidaqmx", NidaqmxBackend)],
)
def test_make_backend_builds_the_named_backend(name, cls):
    assert type(make_backend(DriverParams(backend=name))) is cls


def test_driver_params_reject_limits_outside_the_valve():
    with pytest.raises(ValueError):
        DriverParams(limits=ValveLimits(p_min=1e3))
