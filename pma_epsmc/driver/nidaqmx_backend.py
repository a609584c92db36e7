"""
Current NI boards through NI's ``nidaqmx`` package (the optional ``nidaqmx`` extra).

Two tasks: one analog input channel for the sensor, one analog output channel
for the valve (two for an antagonistic pair, ``ao_channel2``: both in the one
output task, written together), each a single on-demand sample per call.  With ``hw_timed``
the input runs hardware-timed single point at ``1 / period`` and each read
first waits for the board's sample clock (on boards and platforms that
support it), so the hardware paces the loop.  Like comedi, a DAQmx rig keeps
its last output if the driver process dies: it needs a hardware relief valve
or watchdog (``docs/wiring.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib
from typing import Any, Sequence, TYPE_CHECKING

from pma_epsmc.driver.backend import Backend, BackendError, BackendUnavailable
from pma_epsmc.driver.chain import Dac
from pma_epsmc.params.spec import param

if TYPE_CHECKING:
    from pma_epsmc.driver.config import DriverParams

#: Terminal configurations offered (names of ``nidaqmx.constants.TerminalConfiguration``).
TERMINALS = ("RSE", "NRSE", "DIFF", "DEFAULT")


@dataclass(frozen=True)
class NidaqmxParams:
    """Channels and ranges on an NI-DAQmx board."""

    ai_channel: str = param(
        "Dev1/ai0", description="sensor input (physical channel)", read_only=True
    )
    ai_min: float = param(0.0, -10.0, 10.0, "lowest expected sensor voltage", "V", read_only=True)
    ai_max: float = param(5.0, -10.0, 10.0, "highest expected sensor voltage", "V", read_only=True)
    terminal: str = param(
        "RSE", choices=TERMINALS, description="input terminal configuration", read_only=True
    )
    ao_channel: str = param(
        "Dev1/ao0", description="valve output (physical channel)", read_only=True
    )
    ao_channel2: str = param(
        "", read_only=True,
        description=(
            "second valve output (physical channel, same range): an antagonistic pair's "
            "antagonist (pair.enabled); empty: none"
        ),
    )
    ao_min: float = param(0.0, -10.0, 10.0, "lowest valve voltage", "V", read_only=True)
    ao_max: float = param(5.0, -10.0, 10.0, "highest valve voltage", "V", read_only=True)
    hw_timed: bool = param(
        False, description="hardware-timed single point input (board paces the loop)",
        read_only=True,
    )


class NidaqmxBackend(Backend):
    """
    Sensor and valve through NI-DAQmx.

    Parameters
    ----------
    params:
        Channels and ranges.
    period:
        Sample period for ``hw_timed`` [s].
    vent_volts:
        The valve's vent voltage.
    module:
        The ``nidaqmx`` package, imported at :meth:`open` unless given (the
        tests give a fake at the API boundary).

    """

    name = "nidaqmx"
    groups = {"nidaqmx": NidaqmxParams}

    def __init__(
        self,
        params: NidaqmxParams,
        period: float = 1e-3,
        vent_volts: float = 0.0,
        module: Any = None,
    ) -> None:
        super().__init__()
        self.params = params
        self.paced = params.hw_timed
        self.period = period
        self.vent_volts = vent_volts
        self._nidaqmx = module
        self._ai: Any = None
        self._ao: Any = None
        self.late = 0
        #: The AO channel of each valve, the first valve's first.
        self.ao_channels = tuple(c for c in (params.ao_channel, params.ao_channel2) if c)
        self.valve_channels = len(self.ao_channels)

    @classmethod
    def from_params(cls, params: "DriverParams") -> "NidaqmxBackend":
        """Return the backend on ``nidaqmx.*`` at ``period``, venting at the valve's ``v_lo``."""
        return cls(params.nidaqmx, params.period, params.valve.v_lo)

    def _module(self) -> Any:
        if self._nidaqmx is None:
            try:
                self._nidaqmx = importlib.import_module("nidaqmx")
            except ImportError as exc:
                raise BackendUnavailable(
                    "the nidaqmx backend needs NI's nidaqmx package and the NI-DAQmx driver: "
                    "pip install 'pma_epsmc[nidaqmx]' (or pip install nidaqmx)"
                ) from exc
        return self._nidaqmx

    def open(self) -> None:
        """Create and start both tasks, learn the output's resolution and vent."""
        ni = self._module()
        p = self.params
        constants = ni.constants
        try:
            self._ai = ni.Task()
            self._ai.ai_channels.add_ai_voltage_chan(
                p.ai_channel, min_val=p.ai_min, max_val=p.ai_max,
                terminal_config=_terminal(constants.TerminalConfiguration, p.terminal),
            )
            if p.hw_timed:
                self._ai.timing.cfg_samp_clk_timing(
                    1.0 / self.period,
                    sample_mode=constants.AcquisitionType.HW_TIMED_SINGLE_POINT,
                )
            self._ao = ni.Task()
            chan, *_ = [
                self._ao.ao_channels.add_ao_voltage_chan(name, min_val=p.ao_min, max_val=p.ao_max)
                for name in self.ao_channels
            ]
            bits = int(round(chan.ao_resolution))
            self._dac = Dac(chan.ao_dac_rng_low, chan.ao_dac_rng_high, (1 << bits) - 1)
            self._ai.start()
            self._ao.start()
        except ni.errors.Error as exc:
            self._close_tasks()
            raise BackendUnavailable(f"NI-DAQmx: {exc}") from exc
        self.vent()

    def read_position_voltage(self) -> float:
        """One sample of the sensor channel [V] (after the sample clock, if hardware-timed)."""
        ni = self._module()
        try:
            if self.params.hw_timed and self._ai.wait_for_next_sample_clock():
                self.late += 1
            return float(self._ai.read())
        except ni.errors.Error as exc:
            raise BackendError(f"NI-DAQmx read {self.params.ai_channel}: {exc}") from exc
        except AttributeError as exc:  # no task: not open
            raise BackendError("nidaqmx: not open") from exc

    def write_valve_voltage(self, volts: float) -> None:
        """Write the highest DAC code not above ``volts`` on the first valve, vent any other."""
        self.write_valve_voltages([volts] + [self.vent_volts] * (self.valve_channels - 1))

    def write_valve_voltages(self, volts: Sequence[float]) -> None:
        """Write every valve's channel in one sample of the output task, the first's first."""
        self.check_channels(volts)
        ni = self._module()
        values = [self.dac.volts(self.dac.code(v)) for v in volts]
        try:
            self._ao.write(values if len(values) > 1 else values[0])
        except ni.errors.Error as exc:
            raise BackendError(f"NI-DAQmx write {', '.join(self.ao_channels)}: {exc}") from exc
        except AttributeError as exc:
            raise BackendError("nidaqmx: not open") from exc

    def vent(self) -> None:
        """Write the vent voltage on every valve's channel."""
        self.write_valve_voltages([self.vent_volts] * self.valve_channels)

    def close(self) -> None:
        """Vent (best effort) and close both tasks."""
        if self._ao is None and self._ai is None:
            return
        try:
            if self._ao is not None:
                self.vent()
        finally:
            self._close_tasks()

    def _close_tasks(self) -> None:
        for task in (self._ai, self._ao):
            if task is not None:
                try:
                    task.close()
                except Exception:  # closing a broken task must not mask the first error
                    pass
        self._ai = self._ao = None

    def status(self) -> dict[str, Any]:
        """Channels and late sample clocks for the diagnostics."""
        p = self.params
        return {"ai": p.ai_channel, "ao": ", ".join(self.ao_channels),
                "late_sample_clocks": self.late}


def _terminal(kinds: Any, name: str) -> Any:
    """``TerminalConfiguration`` member for ``name`` (DIFF is DIFFERENTIAL before nidaqmx 1.0)."""
    member = getattr(kinds, name, None)
    return member if member is not None else getattr(kinds, "DIFFERENTIAL")
