"""
The serial rig: a microcontroller board (ADC for the sensor, DAC for the valve) over USB.

Speaks :mod:`.protocol` (``docs/serial-protocol.md``) through pyserial.  The
board streams one sample per period on its own clock, so reads are paced by
the hardware.  Every host frame resets the board's command timeout; while the
valve is disabled the backend sends heartbeats so the link stays supervised.
Anything the link does wrong beyond the configured tolerance raises
:class:`.backend.BackendError`: silence, late acknowledgements, corrupted frames,
the board venting on its own timeout, a port that disappears.

A board with two valves (an antagonistic pair) says so in its INFO: the
backend then has two :attr:`~.backend.Backend.valve_channels` and writes both
codes in one COMMAND (:meth:`SerialBackend.write_valve_voltages`); VENT and
the board's own timeout vent both.

Given the driver's ``limits.max_rate`` (and the valve's scale), the backend
also sends it as SLEW, in DAC codes per board period, when it opens and when
the limit is tightened live, so the board limits the valve's slew on its own
clock whatever bunching the link does to the COMMANDs.  A board that
predates SLEW refuses it (NAK): the host's own rate limit is then the only
one, which the backend says once (:meth:`SerialBackend.warnings`) and in its
status (``board_slew_refused``).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
import threading
import time
from typing import Any, Callable, Optional, Sequence, TYPE_CHECKING

from pma_epsmc.driver import protocol as P
from pma_epsmc.driver.backend import Backend, BackendError, BackendUnavailable, SelfVented
from pma_epsmc.driver.chain import Dac, ValveScale
from pma_epsmc.params.spec import param

if TYPE_CHECKING:
    from pma_epsmc.driver.config import DriverParams

#: Window over which link errors are counted against ``max_link_errors`` [s].
ERROR_WINDOW = 1.0
#: While disarmed, a HEARTBEAT goes out after this fraction of the firmware timeout in silence.
HEARTBEAT_FRACTION = 0.25


@dataclass(frozen=True)
class SerialParams:
    """The serial link and the tolerances of its supervision."""

    port: str = param(
        "/dev/ttyACM0", description="serial device of the rig's board", read_only=True
    )
    baudrate: int = param(
        921600, 9600, 12_000_000, "UART speed (USB CDC boards ignore it)", "Bd", read_only=True
    )
    firmware_timeout: float = param(
        0.1, 0.005, 6.5, "the board vents by itself after this long without a valid frame", "s",
        read_only=True,
    )
    sample_timeout: float = param(
        0.05, 0.002, 1.0, "no sample from the board for this long is a fault", "s"
    )
    max_link_errors: int = param(
        5, 0, 1000, "bad frames (either direction) tolerated within one second"
    )
    max_ack_lag: int = param(
        50, 1, 30000, "host frames the board may fall behind in acknowledging"
    )
    open_timeout: float = param(
        1.0, 0.05, 30.0, "time the board has to answer HELLO", "s", read_only=True
    )


class BoardTimeout(SelfVented):
    """The board vented and disarmed on its own command timeout: the host fell silent."""


def _lag(sent: int, acked: int) -> int:
    return (sent - acked) & 0xFFFF


def _nak_reason(reason: int) -> str:
    try:
        return P.NakReason(reason).name
    except ValueError:
        return f"reason {reason}"


class SerialBackend(Backend):
    """
    The serial rig on ``port`` (or ``params.port``); ``clock`` is a steady clock [s].

    ``max_rate`` [Pa/s] of a valve of ``valve`` scale: the slew limit sent to
    the board (SLEW); None sends none.
    """

    name = "serial"
    paced = True
    groups = {"serial": SerialParams}

    def __init__(
        self,
        params: SerialParams,
        port: Optional[str] = None,
        clock: Callable[[], float] = time.monotonic,
        max_rate: Optional[float] = None,
        valve: ValveScale = ValveScale(),
    ) -> None:
        super().__init__()
        self.params = params
        self.max_rate = max_rate
        self.valve = valve
        self.board_slew = 0  # step the board acknowledged (0: none yet, or an older board)
        self._slew_sent: dict[int, int] = {}  # seq of each SLEW -> its step
        self.slew_refused = False  # the board answered a SLEW with NAK
        self._warnings: collections.deque[str] = collections.deque()
        self.port_name = port or params.port
        self._clock = clock
        self._port: Any = None
        self._decoder = P.Decoder()
        self._seq = 0
        self._send_lock = threading.Lock()
        self._last_tx = -float("inf")
        self._arm_seq: Optional[int] = None  # seq of the ARM while enabled
        self._errors: collections.deque[float] = collections.deque()
        self._seen_bad = 0
        self._seen_rx_errors: Optional[int] = None
        self.info: Optional[P.Info] = None
        self._adc: Optional[Dac] = None
        self.counts = {
            "samples": 0, "skipped": 0, "naks": 0, "link_errors": 0, "board_rx_errors": 0,
        }
        self.ack_lag = 0

    @classmethod
    def from_params(cls, params: "DriverParams") -> "SerialBackend":
        """Return the backend of the board on ``serial.port``, slewing at ``limits.max_rate``."""
        return cls(params.serial, max_rate=params.limits.max_rate, valve=params.valve)

    def retune(self, params: "DriverParams") -> None:
        """
        Use the new (live-tunable) supervision tolerances ``params.serial`` from now on.

        A lower ``limits.max_rate`` (the driver only lowers it) is sent to the
        board at once when the port is open (else when it opens).
        """
        self.params = params.serial
        rate = params.limits.max_rate
        if self.max_rate is not None and rate < self.max_rate:
            self.max_rate = rate
            if self.info is not None and self._port is not None:
                self._send_slew()

    @property
    def read_timeout(self) -> float:
        """Return ``serial.sample_timeout``: a read without a sample for that long raises."""
        return self.params.sample_timeout

    def slew_step(self) -> int:
        """Largest DAC code change per board period at ``max_rate``: rounded down, at least 1."""
        assert self.max_rate is not None and self.info is not None
        v = self.valve
        volts = self.max_rate * self.period * (v.v_hi - v.v_lo) / (v.p_hi - v.p_lo)
        return min(max(1, self.dac.code(self.dac.v_min + volts)), 0xFFFF)

    def _send_slew(self) -> None:
        step = self.slew_step()
        self._slew_sent[self._send(P.Type.SLEW, P.pack_u16(step))] = step

    def open(self) -> None:
        """Open the port, greet the board (HELLO -> INFO) and leave the valve vented."""
        try:
            import serial
        except ImportError as exc:
            raise BackendUnavailable(
                "the serial backend needs pyserial: pip install pyserial "
                "(or the package's 'serial' extra)"
            ) from exc
        try:
            self._port = serial.Serial(
                self.port_name, self.params.baudrate, timeout=0.001,
                write_timeout=self.params.sample_timeout, exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise BackendUnavailable(f"cannot open serial port {self.port_name}: {exc}") from exc
        self._port.reset_input_buffer()
        self._decoder = P.Decoder()
        self._send(P.Type.HELLO)
        deadline = self._clock() + self.params.open_timeout
        while self.info is None:
            for frame in self._receive():
                if frame.type == P.Type.INFO:
                    self._set_info(P.unpack(P.Info, frame.payload))
            if self.info is None and self._clock() > deadline:
                self.close()
                raise BackendUnavailable(
                    f"no answer to HELLO from {self.port_name} within "
                    f"{self.params.open_timeout:g} s: is it the rig's board?"
                )
        if self.max_rate is not None:
            self._send_slew()

    def _set_info(self, info: P.Info) -> None:
        if info.version != P.VERSION:
            raise BackendError(f"board speaks protocol {info.version}, host {P.VERSION}")
        self.info = info
        self.period = info.period_us * 1e-6
        self._dac = Dac(info.dac_min_uv * 1e-6, info.dac_max_uv * 1e-6, (1 << info.dac_bits) - 1)
        self.valve_channels = info.valves
        self._adc = Dac(info.adc_min_uv * 1e-6, info.adc_max_uv * 1e-6, (1 << info.adc_bits) - 1)

    def enable(self) -> None:
        """ARM the board's valve output with the configured firmware timeout."""
        timeout_ms = max(1, round(self.params.firmware_timeout * 1e3))
        self._arm_seq = self._send(P.Type.ARM, P.pack_u16(timeout_ms))

    def read_position_voltage(self) -> float:
        """
        Wait for the board's next sample (the freshest, if several are queued).

        Returns after the first read that completes a sample: each read takes
        every byte waiting, so a backlog is skipped at once.  Waiting for the
        port to fall quiet instead would never return on a host slower than
        the board's period, and the host, which answers samples, would
        fall silent until the board's command timeout vented the valve.
        """
        deadline = self._clock() + self.params.sample_timeout
        latest: Optional[P.Sample] = None
        while latest is None:
            expired = self._clock() > deadline  # before the read: a stalled host reads once more
            for frame in self._receive():
                if frame.type == P.Type.SAMPLE:
                    if latest is not None:
                        self.counts["skipped"] += 1
                    latest = P.unpack(P.Sample, frame.payload)
                    self._check_sample(latest)
                elif frame.type == P.Type.NAK:
                    self.counts["naks"] += 1
                    self._check_nak(P.unpack(P.Nak, frame.payload))
                elif frame.type == P.Type.ACK:
                    ack = P.unpack(P.Ack, frame.payload)
                    if ack.type == P.Type.SLEW and ack.seq in self._slew_sent:
                        self.board_slew = self._slew_sent.pop(ack.seq)
            self._check_link()
            if expired and latest is None:
                raise BackendError(
                    f"no sample from the board for {self.params.sample_timeout * 1e3:.0f} ms "
                    "(late or lost replies)"
                )
        self.counts["samples"] += 1
        quiet = self._clock() - self._last_tx
        if self._arm_seq is None and quiet > self.params.firmware_timeout * HEARTBEAT_FRACTION:
            self._send(P.Type.HEARTBEAT)
        assert self._adc is not None
        return self._adc.volts(latest.adc)

    def _check_nak(self, nak: P.Nak) -> None:
        """Note a NAK of a SLEW (an older board) and say so once: only the host limits then."""
        if self._slew_sent.pop(nak.seq, None) is None or self.slew_refused:
            return
        self.slew_refused = True
        self._warnings.append(
            f"board {self.port_name} refused SLEW (NAK {_nak_reason(nak.reason)}): it predates "
            "SLEW, so only the host's limits.max_rate bounds the valve's slew; COMMANDs "
            "the link delivers in a bunch can step the valve by more than one period's "
            "rate (docs/serial-protocol.md)"
        )

    def warnings(self) -> list[str]:
        """Return, and forget, what the board did that the driver should warn of (once each)."""
        out = []
        while self._warnings:
            out.append(self._warnings.popleft())
        return out

    def _check_sample(self, s: P.Sample) -> None:
        if self._seen_rx_errors is not None:
            new = (s.rx_errors - self._seen_rx_errors) & 0xFF
            self.counts["board_rx_errors"] += new
            self._link_errors(new)
        self._seen_rx_errors = s.rx_errors
        self.ack_lag = _lag(self._seq - 1, s.ack_seq)
        if self.ack_lag > self.params.max_ack_lag:
            raise BackendError(
                f"board acknowledges {self.ack_lag} frames late (late replies; "
                f"tolerance {self.params.max_ack_lag})"
            )
        if self._arm_seq is not None and _lag(s.ack_seq, self._arm_seq) < 0x8000:
            if s.flags & P.Flag.TIMEOUT:
                raise BoardTimeout("board vented on its own command timeout (host too slow)")
            if not s.flags & P.Flag.ARMED:
                raise BackendError("board disarmed the valve by itself")

    def _link_errors(self, n: int) -> None:
        now = self._clock()
        self.counts["link_errors"] += n
        self._errors.extend([now] * n)

    def _check_link(self) -> None:
        bad = self._decoder.bad_frames + self._decoder.resyncs
        self._link_errors(bad - self._seen_bad)
        self._seen_bad = bad
        now = self._clock()
        while self._errors and now - self._errors[0] > ERROR_WINDOW:
            self._errors.popleft()
        if len(self._errors) > self.params.max_link_errors:
            raise BackendError(
                f"serial link corrupted: {len(self._errors)} bad frames or resyncs in "
                f"{ERROR_WINDOW:g} s ({self._decoder.bad_frames} bad frames, "
                f"{self._decoder.garbage} garbage bytes so far)"
            )

    def write_valve_voltage(self, volts: float) -> None:
        """Send the (first) valve's DAC code of ``volts`` (the highest code not above it)."""
        self._command([volts])

    def write_valve_voltages(self, volts: Sequence[float]) -> None:
        """Send every valve's DAC code in one COMMAND, the first valve's first."""
        self.check_channels(volts)
        self._command(volts)

    def _command(self, volts: Sequence[float]) -> None:
        if self._arm_seq is None:
            raise BackendError("valve written while disabled")
        self._send(P.Type.COMMAND, P.pack_codes([self.dac.code(v) for v in volts]))

    def vent(self) -> None:
        """Send VENT: the board vents and disarms the valve (every valve)."""
        self._arm_seq = None
        self._send(P.Type.VENT)

    def close(self) -> None:
        """Vent (best effort: a lost port cannot be told) and close the port."""
        if self._port is None:
            return
        try:
            self.vent()
        except BackendError:
            pass
        try:
            self._port.close()
        except OSError:
            pass
        self._port = None

    def status(self) -> dict[str, Any]:
        """Link counters for the diagnostics."""
        d = self._decoder
        return dict(
            port=self.port_name,
            bad_frames=d.bad_frames,
            garbage_bytes=d.garbage,
            resyncs=d.resyncs,
            ack_lag=self.ack_lag,
            board_slew=self.board_slew,
            board_slew_refused=self.slew_refused,
            firmware_timeout=self.params.firmware_timeout,
            **self.counts,
        )

    def _send(self, ftype: P.Type, payload: bytes = b"") -> int:
        if self._port is None:
            raise BackendError(f"serial port {self.port_name} is not open")
        with self._send_lock:  # the node writes from two threads
            seq = self._seq
            self._seq = (seq + 1) & 0xFFFF
            try:
                self._port.write(P.encode(ftype, seq, payload))
            except Exception as exc:  # SerialException, SerialTimeoutException, OSError
                raise BackendError(f"serial port {self.port_name} lost: {exc}") from exc
            self._last_tx = self._clock()
        return seq

    def _receive(self) -> list[P.Frame]:
        try:
            data = self._port.read(max(1, self._port.in_waiting))
        except Exception as exc:  # SerialException on a port that disappeared
            raise BackendError(f"serial port {self.port_name} lost: {exc}") from exc
        return self._decoder.feed(data) if data else []
