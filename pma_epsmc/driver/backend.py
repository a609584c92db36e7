"""
The one small interface every DAQ backend implements.

A backend moves volts, nothing else: it reads the position sensor's voltage
and writes the valve's command voltage (each valve's, on a device that drives
an antagonistic pair's two: :attr:`Backend.valve_channels`).  SI conversion, limits and checks are
the signal chain's (:mod:`.chain`); pacing, watchdogs and ROS are the node's.
Any failure raises :class:`BackendError`, on which the caller vents and
reports; :class:`BackendUnavailable` says the backend cannot run on this
machine at all (library, package or device missing) and why, and
:class:`SelfVented` that the device vented on its own watchdog (the serial
board's command timeout), which the driver may recover from by re-arming.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, Mapping, Optional, Sequence, TYPE_CHECKING

from pma_epsmc.driver.chain import Dac

if TYPE_CHECKING:
    from pma_epsmc.driver.config import DriverParams


class BackendError(RuntimeError):
    """The device or its link failed; the valve must be treated as uncontrolled."""


class BackendUnavailable(BackendError):
    """The backend cannot be used here: a library, package or device is missing."""


class SelfVented(BackendError):
    """
    The device vented and disabled the valve on its own watchdog: the host fell silent.

    Raised by :meth:`Backend.read_position_voltage` on devices that have such
    a watchdog; :meth:`Backend.enable` arms the valve again.  Whether that is
    allowed is the driver's rule (:meth:`.supervisor.DriverSupervisor.self_vented`).
    """


class Backend(ABC):
    """
    Open, read the position voltage, write the valve voltage, vent, close.

    ``paced`` is True where :meth:`read_position_voltage` blocks until the
    hardware's next sample (the hardware clock paces the loop); otherwise the
    caller paces it with a steady-clock timer.  ``dac`` is the valve output's
    resolution and range, known once open; ``period`` the hardware's sample
    period [s] where it has one.

    A backend declares what the driver needs to offer it: ``name`` (the
    ``backend`` parameter's value), ``groups`` (the parameter groups it reads,
    ``{prefix: spec dataclass}``: ``{"serial": SerialParams}`` is
    ``serial.*``; two backends may share one) and :meth:`from_params`; its
    registration (:func:`pma_epsmc.driver.config.register`) does the rest.
    """

    name: ClassVar[str]
    paced: ClassVar[bool] = False
    groups: ClassVar[Mapping[str, type]] = {}
    #: Valve outputs the device drives (an antagonistic pair needs two), known once open:
    #: comedi and NI-DAQmx from their parameters (a second AO channel), the serial
    #: board from its INFO.
    valve_channels: int = 1

    def __init__(self) -> None:
        self._dac: Optional[Dac] = None
        self.period: Optional[float] = None

    @property
    def read_timeout(self) -> Optional[float]:
        """
        Return how long a read may go without a sample before the device counts as lost [s].

        A backend whose read gives up on its own after a time says it (the
        serial board: ``serial.sample_timeout``); None leaves the driver's
        ``command_timeout``.  The driver checks it from its executor too,
        so a read blocked in the device still faults.
        """
        return None

    @classmethod
    def from_params(cls, params: "DriverParams") -> "Backend":
        """Build the backend, not yet open, from the driver's whole parameter tree."""
        raise NotImplementedError(f"{cls.__name__} does not say how DriverParams build it")

    @property
    def dac(self) -> Dac:
        """Return the valve DAC (raises BackendError before :meth:`open`)."""
        if self._dac is None:
            raise BackendError(f"{self.name}: not open")
        return self._dac

    @abstractmethod
    def open(self) -> None:
        """Open the device with the valve vented; raise BackendUnavailable with the reason."""

    def enable(self) -> None:
        """Enable the valve output (where the device has such a switch)."""

    @abstractmethod
    def read_position_voltage(self) -> float:
        """Return the sensor voltage [V] of one sample."""

    @abstractmethod
    def write_valve_voltage(self, volts: float) -> None:
        """
        Write the valve command voltage [V] (on a DAC code; see :class:`.chain.Dac`).

        On a device with more valve channels, the first's; every other is vented.
        """

    def write_valve_voltages(self, volts: Sequence[float]) -> None:
        """
        Write every valve output at once, one voltage per channel in channel order.

        The default serves a one-channel device; a backend with
        :attr:`valve_channels` > 1 overrides it (checking the count with
        :meth:`check_channels`), and its :meth:`vent` vents them all.
        """
        self.check_channels(volts)
        self.write_valve_voltage(volts[0])

    def check_channels(self, volts: Sequence[float]) -> None:
        """Raise BackendError unless ``volts`` holds one voltage per valve channel."""
        if len(volts) != self.valve_channels:
            raise BackendError(
                f"{self.name}: {len(volts)} valve voltages for {self.valve_channels} channel(s)"
            )

    @abstractmethod
    def vent(self) -> None:
        """Vent the valve now (every channel; and disable it where the device has a switch)."""

    @abstractmethod
    def close(self) -> None:
        """Vent and release the device; safe to call twice."""

    def retune(self, params: "DriverParams") -> None:
        """
        Take an accepted live parameter change (the driver's whole tree); default: none used.

        Called from any of the driver's threads: swap whole (frozen) objects only.
        """

    def status(self) -> dict[str, Any]:
        """Counters and facts for the diagnostics (name -> value)."""
        return {}

    def warnings(self) -> list[str]:
        """
        Return, and forget, what the device did that the driver should log as a warning.

        Each once (the driver logs what it gets); called from any of the
        driver's threads.  Default: none.
        """
        return []

    def __enter__(self) -> "Backend":
        """Open on entering a ``with`` block."""
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        """Vent and close on leaving it, whatever happened."""
        self.close()
