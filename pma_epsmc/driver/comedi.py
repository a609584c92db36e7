"""
The paper's rig: an NI PCI-6025E on Linux through libcomedi, by a thin ctypes binding.

The ``ni_pcimio`` kernel driver of comedi supports the board (current NI-DAQmx
for Linux does not); userspace needs only ``libcomedi.so.0`` (Debian/Ubuntu
package ``libcomedi0``).  The binding covers the calls the driver uses and
nothing else: ``comedi_open``, ``comedi_close``, ``comedi_data_read``,
``comedi_data_write``, ``comedi_get_maxdata``, ``comedi_get_range``,
``comedi_to_phys``, ``comedi_from_phys`` and, for messages, ``comedi_errno``
and ``comedi_strerror``.

Reads are on demand (one conversion per call), so the node paces the loop
with its steady-clock timer.  PCI-6025E defaults: AI subdevice 0 (range 1 =
+-5 V, referenced single-ended), AO subdevice 1 (range 0 = +-10 V, 12 bit).
A comedi rig has no firmware watchdog: if the driver process dies, the AO
keeps its last voltage; such a rig needs a hardware relief valve or watchdog
(``docs/wiring.md``).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
import errno
from typing import Any, Optional, Sequence, TYPE_CHECKING

from pma_epsmc.driver.backend import Backend, BackendError, BackendUnavailable
from pma_epsmc.driver.chain import Dac
from pma_epsmc.params.spec import param

if TYPE_CHECKING:
    from pma_epsmc.driver.config import DriverParams

#: The shared library, by its SONAME.
LIBRARY = "libcomedi.so.0"
#: comedi's analog reference names -> AREF_* constants.
AREFS = {"ground": 0, "common": 1, "diff": 2, "other": 3}

_INSTALL_HINT = (
    "install it with `sudo apt install libcomedi0` (Debian/Ubuntu); "
    "the board also needs the comedi kernel driver (ni_pcimio for the PCI-6025E)"
)


class ComediRange(ctypes.Structure):
    """``comedi_range``: the physical limits of one range of a channel."""

    _fields_ = [("min", ctypes.c_double), ("max", ctypes.c_double), ("unit", ctypes.c_uint)]


_P_RANGE = ctypes.POINTER(ComediRange)
_P_LSAMPL = ctypes.POINTER(ctypes.c_uint)

#: name -> (restype, argtypes) of every call bound.
_SIGNATURES: dict[str, tuple[Any, list[Any]]] = {
    "comedi_open": (ctypes.c_void_p, [ctypes.c_char_p]),
    "comedi_close": (ctypes.c_int, [ctypes.c_void_p]),
    "comedi_data_read": (
        ctypes.c_int, [ctypes.c_void_p] + [ctypes.c_uint] * 4 + [_P_LSAMPL]
    ),
    "comedi_data_write": (ctypes.c_int, [ctypes.c_void_p] + [ctypes.c_uint] * 5),
    "comedi_get_maxdata": (ctypes.c_uint, [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint]),
    "comedi_get_range": (_P_RANGE, [ctypes.c_void_p] + [ctypes.c_uint] * 3),
    "comedi_to_phys": (ctypes.c_double, [ctypes.c_uint, _P_RANGE, ctypes.c_uint]),
    "comedi_from_phys": (ctypes.c_uint, [ctypes.c_double, _P_RANGE, ctypes.c_uint]),
    "comedi_errno": (ctypes.c_int, []),
    "comedi_strerror": (ctypes.c_char_p, [ctypes.c_int]),
}


def load_library(name: str = LIBRARY) -> Any:
    """Load libcomedi and declare the bound calls; BackendUnavailable if it is missing."""
    try:
        lib = ctypes.CDLL(name)
    except OSError as exc:
        raise BackendUnavailable(f"libcomedi ({name}) not found: {_INSTALL_HINT}") from exc
    for fname, (restype, argtypes) in _SIGNATURES.items():
        fn = getattr(lib, fname)
        fn.restype, fn.argtypes = restype, argtypes
    return lib


class Comedi:
    """
    One open comedi device.

    Parameters
    ----------
    device:
        Device file, e.g. ``/dev/comedi0``.
    lib:
        The loaded library (:func:`load_library`), or anything with the
        same functions (the tests' fake at the library boundary).

    """

    def __init__(self, device: str, lib: Any) -> None:
        self.device = device
        self._lib = lib
        handle = lib.comedi_open(device.encode())
        if not handle:
            code = lib.comedi_errno()
            hint = (
                ": is the comedi kernel driver loaded (modprobe ni_pcimio) and the board "
                "attached (comedi_config)?" if code == errno.ENOENT else ""
            )
            raise BackendUnavailable(f"comedi_open({device}) failed: {self._error(code)}{hint}")
        self._handle = handle

    def _error(self, code: Optional[int] = None) -> str:
        code = self._lib.comedi_errno() if code is None else code
        text = self._lib.comedi_strerror(code)
        return text.decode(errors="replace") if isinstance(text, bytes) else str(text)

    def _check(self, result: int, call: str) -> int:
        if result < 0:
            raise BackendError(f"{call} on {self.device} failed: {self._error()}")
        return result

    def maxdata(self, subdevice: int, channel: int) -> int:
        """Largest sample value of a channel (4095 for 12 bit); BackendError if invalid."""
        value = self._lib.comedi_get_maxdata(self._handle, subdevice, channel)
        if value == 0:
            raise BackendError(
                f"{self.device}: no channel {channel} on subdevice {subdevice} ({self._error()})"
            )
        return int(value)

    def range(self, subdevice: int, channel: int, rng: int) -> Any:
        """Return the ``comedi_range`` (a pointer to it) of range index ``rng``."""
        ptr = self._lib.comedi_get_range(self._handle, subdevice, channel, rng)
        if not ptr:
            raise BackendError(
                f"{self.device}: no range {rng} on subdevice {subdevice} channel {channel}"
            )
        return ptr

    def read(self, subdevice: int, channel: int, rng: int, aref: int) -> int:
        """One on-demand conversion: the raw sample."""
        data = ctypes.c_uint(0)
        self._check(
            self._lib.comedi_data_read(
                self._handle, subdevice, channel, rng, aref, ctypes.pointer(data)
            ),
            "comedi_data_read",
        )
        return int(data.value)

    def write(self, subdevice: int, channel: int, rng: int, aref: int, value: int) -> None:
        """Write the raw sample ``value``."""
        self._check(
            self._lib.comedi_data_write(self._handle, subdevice, channel, rng, aref, value),
            "comedi_data_write",
        )

    def to_phys(self, value: int, rng: Any, maxdata: int) -> float:
        """Raw sample -> volts (NaN where the sample is out of range, comedi's default)."""
        return float(self._lib.comedi_to_phys(value, rng, maxdata))

    def from_phys(self, volts: float, rng: Any, maxdata: int) -> int:
        """Volts -> the nearest raw sample."""
        return int(self._lib.comedi_from_phys(volts, rng, maxdata))

    def close(self) -> None:
        """Close the device (once)."""
        if self._handle:
            self._lib.comedi_close(self._handle)
            self._handle = None


@dataclass(frozen=True)
class ComediParams:
    """Device and channels of a comedi board (defaults: PCI-6025E, ``docs/wiring.md``)."""

    device: str = param("/dev/comedi0", description="comedi device file", read_only=True)
    ai_subdevice: int = param(0, 0, 255, "analog input subdevice", read_only=True)
    ai_channel: int = param(0, 0, 255, "sensor input channel (GA-75 wiper)", read_only=True)
    ai_range: int = param(1, 0, 255, "input range index (PCI-6025E: 1 = +-5 V)", read_only=True)
    ai_aref: str = param(
        "ground", choices=tuple(AREFS), description="input reference (ground = RSE)",
        read_only=True,
    )
    ao_subdevice: int = param(1, 0, 255, "analog output subdevice", read_only=True)
    ao_channel: int = param(0, 0, 255, "valve output channel (ITV1030 input)", read_only=True)
    ao_channel2: int = param(
        -1, -1, 255,
        "second valve output channel on the same subdevice and range: an antagonistic pair's "
        "antagonist (pair.enabled); -1: none",
        read_only=True,
    )
    ao_range: int = param(
        0, 0, 255, "output range index (PCI-6025E: 0 = +-10 V)", read_only=True
    )


class ComediBackend(Backend):
    """
    Sensor on an AI channel, valve on an AO channel of a comedi board (a pair: on two).

    ``vent_volts`` is the valve's vent voltage; ``lib`` defaults to the real
    libcomedi, loaded at :meth:`open`.  With ``ao_channel2`` the second valve
    is on that channel of the same subdevice and range (two channels:
    :meth:`write_valve_voltages`; :meth:`vent` vents both).
    """

    name = "comedi"
    groups = {"comedi": ComediParams}

    def __init__(self, params: ComediParams, vent_volts: float = 0.0, lib: Any = None) -> None:
        super().__init__()
        self.params = params
        self.vent_volts = vent_volts
        self._lib = lib
        self._dev: Optional[Comedi] = None
        #: The AO channel of each valve, the first valve's first.
        self.ao_channels = (params.ao_channel,) + (
            (params.ao_channel2,) if params.ao_channel2 >= 0 else ()
        )
        self.valve_channels = len(self.ao_channels)
        if len(set(self.ao_channels)) != self.valve_channels:
            raise ValueError(f"comedi: ao_channel2 {params.ao_channel2} is ao_channel")

    @classmethod
    def from_params(cls, params: "DriverParams") -> "ComediBackend":
        """Return the backend of the board of ``comedi.*``, venting at the valve's ``v_lo``."""
        return cls(params.comedi, params.valve.v_lo)

    def open(self) -> None:
        """Open the device, look up both channels' ranges and vent."""
        p = self.params
        lib = self._lib if self._lib is not None else load_library()
        dev = Comedi(p.device, lib)
        try:
            self._ai_max = dev.maxdata(p.ai_subdevice, p.ai_channel)
            self._ai_rng = dev.range(p.ai_subdevice, p.ai_channel, p.ai_range)
            self._ao_max = dev.maxdata(p.ao_subdevice, p.ao_channel)
            self._ao_rng = dev.range(p.ao_subdevice, p.ao_channel, p.ao_range)
            for chan in self.ao_channels[1:]:  # the second valve: the same DAC, or refused
                rng = dev.range(p.ao_subdevice, chan, p.ao_range).contents
                first = self._ao_rng.contents
                if dev.maxdata(p.ao_subdevice, chan) != self._ao_max or (
                        (rng.min, rng.max) != (first.min, first.max)):
                    raise BackendError(
                        f"{p.device}: AO channels {p.ao_channel} and {chan} differ in "
                        "resolution or range"
                    )
        except BackendError:
            dev.close()
            raise
        rng = self._ao_rng.contents
        self._dac = Dac(rng.min, rng.max, self._ao_max)
        self._dev = dev
        self.vent()

    def _device(self) -> Comedi:
        if self._dev is None:
            raise BackendError(f"comedi: {self.params.device} is not open")
        return self._dev

    def read_position_voltage(self) -> float:
        """One conversion of the sensor channel [V] (NaN if out of range)."""
        p = self.params
        dev = self._device()
        raw = dev.read(p.ai_subdevice, p.ai_channel, p.ai_range, AREFS[p.ai_aref])
        return dev.to_phys(raw, self._ai_rng, self._ai_max)

    def write_valve_voltage(self, volts: float) -> None:
        """Write the highest AO code not above ``volts`` on the first valve, vent any other."""
        self.write_valve_voltages([volts] + [self.vent_volts] * (self.valve_channels - 1))

    def write_valve_voltages(self, volts: Sequence[float]) -> None:
        """Write each valve's channel, the first valve's first."""
        self.check_channels(volts)
        for chan, v in zip(self.ao_channels, volts):
            self._write(chan, v)

    def _write(self, chan: int, volts: float) -> None:
        p = self.params
        dev = self._device()
        code = dev.from_phys(volts, self._ao_rng, self._ao_max)
        if code > 0 and self.dac.volts(code) > volts + 1e-12:
            code -= 1  # from_phys rounds to nearest; never round the valve up
        dev.write(p.ao_subdevice, chan, p.ao_range, AREFS["ground"], code)

    def vent(self) -> None:
        """Write the vent voltage on every valve's channel (each tried, the first error raised)."""
        errors = []
        for chan in self.ao_channels:
            try:
                self._write(chan, self.vent_volts)
            except BackendError as exc:
                errors.append(exc)
        if errors:
            raise errors[0]

    def close(self) -> None:
        """Vent (best effort) and close the device."""
        if self._dev is None:
            return
        try:
            self.vent()
        finally:
            self._dev.close()
            self._dev = None

    def status(self) -> dict[str, Any]:
        """Device and resolution for the diagnostics."""
        return {"device": self.params.device, "ao_lsb": self._dac.lsb if self._dac else 0.0}
