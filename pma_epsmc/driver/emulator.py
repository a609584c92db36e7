"""
A device emulator: the serial rig's firmware on a pseudo-terminal, driving the simulated rig.

``pma-epsmc emulate`` opens a pseudo-terminal, prints the path of its slave
side (give it to the driver as ``serial.port``) and runs, in real time, what
the board's firmware does: one sample per period from the simulated GA-75 on
a 16-bit ADC, the valve command from a 12-bit DAC into the simulated
ITV1030, the protocol of ``docs/serial-protocol.md``, and the command timeout
that vents the valve by itself when the host goes silent.

With ``--pair`` the board drives two valves, an antagonistic pair's
(:class:`~pma_epsmc.sim.pair.SimPair`, the knee of ``config/knee_pair.yaml``
by default), and its sensor reads the joint's angle as the arc length
``radius * q`` on the pulley (so the driver's ``joint.kind: revolute`` with the
pulley's radius publishes the angle); without it the board is the one-valve
rig and speaks exactly the one-valve frames (:data:`.protocol.ONE_VALVE`).

For tests and benchmarks it injects link and sensor faults (``--fault``) and
records what reached the valve (``--record``, CSV: monotonic time, event,
DAC code, pressure command, detail; a two-valve board writes both valves'
codes and pressures in their columns, space-separated), so that "nothing above
p_max was written" and "vented within the stated time" are checked on what
the valves got.

:class:`Firmware` is the protocol state machine alone (bytes in, bytes out,
time injected); :class:`Emulator` adds the pseudo-terminal, the real-time loop,
the faults and the record.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
import random
import subprocess
import sys
import time
import tty
from typing import Any, Callable, NamedTuple, Optional, Protocol, TextIO, TYPE_CHECKING, Union

from pma_epsmc.driver import protocol as P
from pma_epsmc.driver.backend import BackendError, BackendUnavailable
from pma_epsmc.driver.chain import Dac, ValveScale
from pma_epsmc.driver.serial_backend import SerialBackend, SerialParams
from pma_epsmc.params.files import SOURCE_ROOT
from pma_epsmc.params.spec import param
from pma_epsmc.sim.pair import SimPair

if TYPE_CHECKING:
    from pma_epsmc.driver.config import DriverParams

#: The emulated board: a 16-bit ADC and a 12-bit DAC, both over 0-5 V.
ADC = Dac(0.0, 5.0, 0xFFFF)
DAC = Dac(0.0, 5.0, 0x0FFF)
#: The emulated GA-75 mounting: 0.5 V at x = 0, 30 mm per volt (150 mm over 5 V).
SENSOR_ZERO_V = 0.5
SENSOR_GAIN = 0.03
#: Longest command timeout the board accepts from ARM [ms].
MAX_TIMEOUT_MS = 6500
#: The DAC code that vents the valve (0 V).
VENT_CODE = DAC.code(ValveScale().v_lo)
#: Faults the emulator can inject.
FAULTS = ("garbage", "crc", "late", "rail_lo", "rail_hi", "unplug")
#: Record events after which the valve is vented whatever the DAC said before.
VENTING_EVENTS = ("hello", "vent", "timeout", "stop")
#: How a VENT read during a fault carries the emulator's lateness (see :class:`Emulator`).
LATE_DETAIL = "board late {:.3f} ms"

Log = Callable[[float, str, str], None]


class BoardRig(Protocol):
    """What the board drives: one pressure per valve in, the sensor's position [m] out."""

    params: Any  # with the period ``dt`` [s]

    def command(self, *pressures: float) -> None:
        """Apply one pressure command [Pa] per valve for the coming period."""

    def sample(self) -> float:
        """Return the position [m] the sensor measures now."""

    def step(self) -> None:
        """Advance one period."""


class PairBoardRig:
    """
    The antagonistic pair as the two-valve board sees it: the angle as the pulley's arc [m].

    ``radius * q`` is what a driver with ``joint.kind: revolute`` and the
    pulley's ``joint.radius`` turns back into the angle [rad].
    """

    def __init__(self, pair: SimPair) -> None:
        self.pair = pair
        self.params = pair.params

    def command(self, p_agonist: float, p_antagonist: float) -> None:
        """Apply the agonist's and the antagonist's pressure commands [Pa]."""
        self.pair.command(p_agonist, p_antagonist)

    def sample(self) -> float:
        """Return the encoder's angle as the arc length on the pulley [m]."""
        return self.params.joint.radius * self.pair.sample()

    def step(self) -> None:
        """Advance the pair one period."""
        self.pair.step()


class Firmware:
    """
    The board's protocol and safety logic around a simulated rig (:class:`BoardRig`).

    Parameters
    ----------
    rig:
        The simulated rig, stepped once per :meth:`tick`.
    timeout_ms:
        Command timeout used when ARM asks for 0 (and the most it grants).
    log:
        ``log(now, event, detail)`` for every state change and DAC change.
    valves:
        Valve outputs: 1 (the one-valve board, its short INFO and SAMPLE) or 2
        (an antagonistic pair; ``rig.command`` takes two pressures).  Every
        vent (HELLO, VENT, the timeout, power off) vents all of them.

    A COMMAND sets each valve's target code; every :meth:`tick` moves each
    valve towards its target by at most the host's SLEW step (none until a
    SLEW, and again after HELLO), so COMMANDs the link delivers in a bunch
    cannot step the valve further per period than the host's rate limit
    allows.  A vent is never slew-limited: it goes at once.

    """

    def __init__(
        self, rig: BoardRig, timeout_ms: int = 100, log: Optional[Log] = None, valves: int = 1
    ) -> None:
        if valves not in (1, 2):
            raise ValueError(f"Firmware: one valve or a pair, not {valves}")
        self.rig = rig
        self.valves = valves
        self.valve = ValveScale()
        self.max_timeout_ms = min(timeout_ms, MAX_TIMEOUT_MS)
        self.timeout = timeout_ms * 1e-3
        self._log = log or (lambda now, event, detail: None)
        self._decoder = P.Decoder()
        self._seq = 0
        self.armed = False
        self.timed_out = False
        #: Each valve's DAC code (applied), and the code the last COMMAND asked for.
        self.codes = [VENT_CODE] * valves
        self.targets = [VENT_CODE] * valves
        #: Largest code change per period (SLEW), None: no limit.
        self.max_step: Optional[int] = None
        self.ack_seq = 0
        self.last_rx = -math.inf
        self.adc_override: Optional[int] = None
        self.t0: Optional[float] = None
        self.info = P.Info(
            P.VERSION, 16, 12, round(ADC.v_min * 1e6), round(ADC.v_max * 1e6),
            round(DAC.v_min * 1e6), round(DAC.v_max * 1e6), round(rig.params.dt * 1e6),
            self.max_timeout_ms, valves,
        )

    @property
    def code(self) -> int:
        """Return the DAC code of the first valve, the one-valve board's only one."""
        return self.codes[0]

    def pressure(self, code: int) -> float:
        """Pressure command [Pa] the valve gets from DAC ``code``."""
        return self.valve.pressure(DAC.volts(code))

    def receive(self, data: bytes, now: float) -> bytes:
        """Handle bytes from the host at ``now`` [s]; return the replies."""
        out = b""
        for frame in self._decoder.feed(data):
            self.last_rx = now
            self.ack_seq = frame.seq
            out += self._handle(frame, now)
        return out

    def _handle(self, frame: P.Frame, now: float) -> bytes:
        try:
            if frame.type == P.Type.HELLO:
                self._set_vented(now, "hello", disarm=True)
                self.timed_out = False
                self.max_step = None
                return self._send(P.Type.INFO, P.pack(self.info, one_valve=self.valves == 1))
            if frame.type == P.Type.ARM:
                asked = P.unpack_u16(frame.payload)
                ms = min(asked or self.max_timeout_ms, self.max_timeout_ms)
                self.timeout = ms * 1e-3
                self.armed, self.timed_out = True, False
                self._log(now, "arm", f"timeout {ms} ms")
                return self._ack(frame)
            if frame.type == P.Type.COMMAND:
                codes = P.unpack_codes(frame.payload)  # one code: the first valve's only
                if len(codes) > self.valves:
                    raise ValueError(f"{len(codes)} codes for {self.valves} valve(s)")
                if not self.armed:
                    return self._nak(P.NakReason.NOT_ARMED, frame.seq)
                codes += (VENT_CODE,) * (self.valves - len(codes))  # one code: the rest vented
                self.targets = [min(c, DAC.maxcode) for c in codes]
                return b""
            if frame.type == P.Type.SLEW:
                self.max_step = P.unpack_u16(frame.payload) or None
                self._log(now, "slew", f"{self.max_step} codes per period")
                return self._ack(frame)
            if frame.type == P.Type.VENT:
                self._set_vented(now, "vent", disarm=True)
                return self._ack(frame)
            if frame.type == P.Type.HEARTBEAT:
                return b""
        except ValueError:
            return self._nak(P.NakReason.BAD_LENGTH, frame.seq)
        return self._nak(P.NakReason.UNKNOWN_TYPE, frame.seq)

    def tick(self, now: float) -> bytes:
        """One period at ``now`` [s]: timeout, valve, sample, rig step; return the SAMPLE."""
        if self.t0 is None:
            self.t0 = now
        if self.armed and now - self.last_rx > self.timeout:
            self.timed_out = True
            self._set_vented(now, "timeout", disarm=True)
        self._slew(now)
        rig = self.rig
        rig.command(*(self.pressure(c) for c in self.codes))
        if self.adc_override is not None:
            adc = self.adc_override
        else:
            adc = ADC.code(SENSOR_ZERO_V + rig.sample() / SENSOR_GAIN + 0.5 * ADC.lsb)
        flags = (P.Flag.ARMED if self.armed else 0) | (P.Flag.TIMEOUT if self.timed_out else 0)
        t_us = round((now - self.t0) * 1e6) & 0xFFFFFFFF
        sample = P.Sample(
            t_us, adc, self.codes[0], int(flags), self.ack_seq, self._decoder.bad_frames & 0xFF,
            self.codes[-1],
        )
        rig.step()
        return self._send(P.Type.SAMPLE, P.pack(sample, one_valve=self.valves == 1))

    def power_off(self, now: float) -> None:
        """Cut the board's power: the valve gets no voltage, i.e. it vents."""
        self._set_vented(now, "stop", disarm=True)

    def _slew(self, now: float) -> None:
        step = self.max_step
        codes = [
            t if step is None else c + max(-step, min(step, t - c))
            for c, t in zip(self.codes, self.targets)
        ]
        if codes != self.codes:
            self.codes = codes
            self._log(now, "dac", "")

    def _set_vented(self, now: float, why: str, disarm: bool) -> None:
        self.armed = self.armed and not disarm
        self.codes = [VENT_CODE] * self.valves
        self.targets = list(self.codes)
        self._log(now, why, "")

    def _ack(self, frame: P.Frame) -> bytes:
        return self._send(P.Type.ACK, P.pack(P.Ack(frame.type, frame.seq)))

    def _nak(self, reason: P.NakReason, seq: int) -> bytes:
        return self._send(P.Type.NAK, P.pack(P.Nak(int(reason), seq)))

    def _send(self, ftype: P.Type, payload: bytes) -> bytes:
        seq = self._seq
        self._seq = (seq + 1) & 0xFFFF
        return P.encode(ftype, seq, payload)


class Emulator:
    """
    :class:`Firmware` on a pseudo-terminal in real time, with faults and a record.

    Parameters
    ----------
    rig:
        The simulated rig (its ``dt`` is the sample period).
    valves:
        The board's valve outputs (2: ``rig`` is a :class:`PairBoardRig`).
    timeout_ms:
        The firmware's command timeout.
    record:
        Open text file for the CSV record, or None.
    fault, fault_at, fault_duration:
        Fault to inject (one of :data:`FAULTS`), when (seconds after the
        first ARM, or at :meth:`trigger_fault`, whichever comes first) and
        for how long (``late``, ``garbage``, ``crc``; the others last).

    A real board's periods run on a hardware timer; this one's are a loop
    that a loaded machine wakes late.  It reads the host's frames, runs the
    periods due and writes their samples once per wake-up, and records
    frames at the wake-up's time, so a time measured from the fault to a
    VENT it read holds the loop's lateness at two wake-ups: the one after
    the fault's, which writes the first sample the fault can change (its
    write done, less its period's due time), and the one that read the
    VENT (its wake-up less the due time of its first period).  Each
    ``vent`` of the record during a fault carries their sum, the
    :attr:`lateness` then (:data:`LATE_DETAIL`, :attr:`Event.late`).

    """

    def __init__(
        self,
        rig: BoardRig,
        timeout_ms: int = 100,
        record: Optional[TextIO] = None,
        fault: Optional[str] = None,
        fault_at: float = 1.0,
        fault_duration: float = math.inf,
        seed: int = 0,
        valves: int = 1,
    ) -> None:
        if fault is not None and fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r}; choose from {list(FAULTS)}")
        self._record = record
        self.firmware = Firmware(rig, timeout_ms, self._log, valves)
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self.master, False)
        self.port = os.ttyname(self._slave)
        self.fault = fault
        self.fault_at = fault_at
        self.fault_duration = fault_duration
        self._fault_t: Optional[float] = None
        self._fault_now = False
        #: Lateness of the first write after the fault's wake-up [s] (None: none yet).
        self._first_late: Optional[float] = None
        #: Lateness of the current wake-up [s].
        self._wake_late = 0.0
        self._armed_since: Optional[float] = None
        self._held = b""
        self._rng = random.Random(seed)
        self.dropped = 0
        self._stop = False
        self._log(time.monotonic(), "start", self.port)

    def _log(self, now: float, event: str, detail: str) -> None:
        if self._fault_t is not None and event == "vent":
            detail = LATE_DETAIL.format(self.lateness * 1e3)
        if self._record is not None:
            fw = self.firmware
            codes = " ".join(str(c) for c in fw.codes)
            ps = " ".join(f"{fw.pressure(c):.1f}" for c in fw.codes)
            self._record.write(f"{now:.6f},{event},{codes},{ps},{detail}\n")
            if event != "dac":
                self._record.flush()

    @property
    def lateness(self) -> float:
        """Return the loop's lateness in a VENT read now during a fault [s] (see the class)."""
        return (self._first_late or 0.0) + self._wake_late

    def stop(self) -> None:
        """Make :meth:`run` return after the current period."""
        self._stop = True

    def trigger_fault(self) -> None:
        """Start the configured fault in the next period (``pma-epsmc emulate``: SIGUSR1)."""
        self._fault_now = True

    def run(self, duration: float = math.inf, parent: Optional[int] = None) -> None:
        """Run in real time for ``duration`` seconds, until :meth:`stop` or ``parent`` exits."""
        dt = self.firmware.rig.params.dt
        start = time.monotonic()
        deadline = start
        ticks = 0
        while not self._stop and time.monotonic() - start < duration:
            ticks += 1
            if ticks % 20 == 0 and self._record is not None:
                self._record.flush()  # readers see DAC changes within 20 ms
            if parent is not None and ticks % 100 == 0 and os.getppid() != parent:
                break
            now = time.monotonic()
            first, due = deadline, 0
            self._wake_late = max(0.0, now - first)
            out = self.firmware.receive(self._read(), now)
            while deadline <= now and due < 100:
                out += self.firmware.tick(deadline)
                deadline += dt
                due += 1
            if deadline <= now:  # too far behind: resynchronise instead of racing
                deadline = now + dt
            faulted = self._fault_t is not None
            self._write(self._inject(out, now))
            if faulted and due and self._first_late is None:
                self._first_late = time.monotonic() - first
            time.sleep(max(0.0, deadline - time.monotonic()))
        self.firmware.power_off(time.monotonic())
        self.close()

    def _in_fault(self, now: float) -> bool:
        if self.fault is None:
            return False
        if self._fault_t is None:
            if self._armed_since is None and self.firmware.armed:
                self._armed_since = now
            due = self._armed_since is not None and now - self._armed_since >= self.fault_at
            if not (due or self._fault_now):
                return False
            self._fault_t = now
            self._log(now, "fault", self.fault)
            if self.fault == "unplug":
                os.close(self.master)
                self.master = -1
        return now - self._fault_t < self.fault_duration

    def _inject(self, out: bytes, now: float) -> bytes:
        fw = self.firmware
        active = self._in_fault(now)
        if self.fault in ("rail_lo", "rail_hi"):
            fw.adc_override = (0 if self.fault == "rail_lo" else ADC.maxcode) if active else None
        elif self.fault == "garbage" and active and out:
            out = bytes(self._rng.getrandbits(8) for _ in range(24)) + out
        elif self.fault == "crc" and active and out:
            out = bytes(out[:-1]) + bytes([out[-1] ^ 0xFF])
        elif self.fault == "late":
            if active:
                self._held += out
                return b""
            out, self._held = self._held + out, b""
        return out

    def _read(self) -> bytes:
        if self.master < 0:
            return b""
        try:
            return os.read(self.master, 4096)
        except OSError:  # nothing waiting (EAGAIN), or the host side is gone (EIO)
            return b""

    def _write(self, data: bytes) -> None:
        if self.master < 0 or not data:
            return
        try:
            n = os.write(self.master, data)
        except OSError:  # buffer full (EAGAIN) or host gone: the bytes are lost
            n = 0
        self.dropped += len(data) - n

    def close(self) -> None:
        """Close both sides of the pseudo-terminal."""
        for fd in (self.master, self._slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self._slave = -1


def cli_process(
    *args: str, env: Optional[dict[str, str]] = None, **popen: Any
) -> subprocess.Popen:
    """
    Start ``pma-epsmc ARGS`` in a new process (``env`` over this one's environment).

    The child finds this checkout of the package whether or not it is installed.
    """
    child = dict(os.environ, **(env or {}))
    path = [str(SOURCE_ROOT), child.get("PYTHONPATH")]
    child["PYTHONPATH"] = os.pathsep.join(filter(None, path))
    return subprocess.Popen([sys.executable, "-m", "pma_epsmc.cli", *args], env=child, **popen)


def wait_until(predicate: Callable[[], bool], timeout: float, poll: float = 0.01) -> bool:
    """Poll ``predicate`` until it holds (True) or ``timeout`` [s] has passed (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll)
    return bool(predicate())


def stop_process(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    """Terminate ``proc`` if it runs; kill it if it has not gone within ``timeout`` [s]."""
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def spawn(*options: str) -> tuple[subprocess.Popen, str]:
    """Start ``pma-epsmc emulate OPTIONS`` in a new process; return it and its port."""
    proc = cli_process("emulate", *options, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    port = proc.stdout.readline().strip()
    if not port:
        proc.wait(5)
        raise RuntimeError(f"emulator exited with {proc.returncode} before printing its port")
    return proc, port


@dataclass(frozen=True)
class EmulatedParams:
    """The emulator the ``emulated`` backend starts (as ``pma-epsmc emulate`` would)."""

    rig_file: str = param(
        "", description="rig parameter file for the emulator (empty: pma-bench-v1)",
        read_only=True,
    )
    record: str = param(
        "", description="CSV record of what reached the emulated valve (empty: none)",
        read_only=True,
    )
    pair_file: str = param(
        "", read_only=True,
        description=(
            "with pair.enabled: the pair's parameter file for the two-valve emulator "
            "(empty: the shipped knee, config/knee_pair.yaml's)"
        ),
    )


class EmulatedBackend(SerialBackend):
    """
    The serial backend on an emulator it starts itself (``backend: emulated``).

    The emulator runs in its own process, exactly as ``pma-epsmc emulate``
    would, so killing the driver still leaves the emulated firmware to vent.
    ``pair``: the two-valve board of the pair of ``pair_file`` (empty: the
    shipped knee), ``pma-epsmc emulate --pair``.
    """

    name = "emulated"
    groups = {"serial": SerialParams, "emulated": EmulatedParams}

    def __init__(
        self, params: SerialParams, rig_file: str = "", record: str = "", pair: bool = False,
        pair_file: str = "", max_rate: Optional[float] = None, valve: ValveScale = ValveScale(),
    ) -> None:
        super().__init__(params, "(emulator not started)", max_rate=max_rate, valve=valve)
        self._options = [
            "--timeout-ms", str(max(1, round(params.firmware_timeout * 1e3))),
            "--parent", str(os.getpid()),
        ]
        if pair:
            self._options += ["--pair", *([pair_file] if pair_file else [])]
        elif rig_file:
            self._options += ["--rig", rig_file]
        if record:
            self._options += ["--record", record]
        self._proc: Optional[subprocess.Popen] = None

    @classmethod
    def from_params(cls, params: "DriverParams") -> "EmulatedBackend":
        """Return the backend on an emulator of ``emulated.*`` (a pair's with ``pair.enabled``)."""
        e = params.emulated
        return cls(
            params.serial, e.rig_file, e.record, params.pair.enabled, e.pair_file,
            params.limits.max_rate, params.valve,
        )

    def open(self) -> None:
        """Start the emulator, then open its port as the serial backend does."""
        try:
            self._proc, self.port_name = spawn(*self._options)
        except (OSError, RuntimeError) as exc:
            raise BackendUnavailable(f"cannot start the rig emulator: {exc}") from exc
        try:
            super().open()
        except BackendError:
            self._stop_emulator()
            raise

    def close(self) -> None:
        """Close the port and stop the emulator."""
        super().close()
        self._stop_emulator()

    def _stop_emulator(self) -> None:
        if self._proc is not None:
            stop_process(self._proc)
            self._proc = None


class Event(NamedTuple):
    """One line of an emulator record."""

    t: float  # monotonic time [s] (the same clock in every process of this machine)
    event: str  # start, hello, arm, slew, dac, vent, timeout, fault, stop
    code: int  # (first) valve's DAC code after the event
    pressure: float  # pressure command the (first) valve got [Pa]
    detail: str
    codes: tuple[int, ...] = ()  # every valve's code (empty: ``code`` is the only one)
    pressures: tuple[float, ...] = ()  # every valve's pressure command [Pa]

    @property
    def late(self) -> float:
        """Return the emulator's lateness a VENT read during a fault carries [s] (else 0)."""
        head = LATE_DETAIL.partition("{")[0]
        if not self.detail.startswith(head):
            return 0.0
        return float(self.detail[len(head):].split()[0]) * 1e-3

    @property
    def vented(self) -> bool:
        """Tell whether every valve is at the vent code."""
        return all(c == VENT_CODE for c in self.codes or (self.code,))


def read_record(path: Union[str, Path]) -> list[Event]:
    """
    Return the events of an emulator record (``--record``), in order.

    A record is read while the emulator writes it: a last line without its
    newline is still being written (a flush can end mid-line) and is left out.
    """
    events = []
    for line in Path(path).read_text(encoding="utf-8").split("\n")[:-1]:
        t, event, code, pressure, detail = line.split(",", 4)
        codes = tuple(int(c) for c in code.split())
        pressures = tuple(float(p) for p in pressure.split())
        events.append(Event(float(t), event, codes[0], pressures[0], detail, codes, pressures))
    return events


def vented_at(events: list[Event], after: float) -> Optional[float]:
    """
    When the valve (every valve) was vented for good, at or after ``after``; None if driven.

    ``after`` itself if the valve was already vented then and stayed so.
    """
    since: Optional[float] = None
    for e in events:
        if e.event in VENTING_EVENTS or e.vented:
            since = e.t if since is None else since
        elif e.event == "dac":
            since = None
    return None if since is None else max(since, after)
