"""The target and its budget: the JeVois A33's cores, clock and IPC, and what a frame must fit in.

Time on the A33 = critical-path instructions / (IPC x clock) (:func:`emulated_time_s`). The
model's one free parameter is the IPC, :data:`DEFAULT_IPC`; :func:`calibrate_ipc` derives it
from a frame rate measured on a real camera.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any

from deckmark.errors import DeckmarkError



A33_CLOCK_HZ = 1.35e9          # Allwinner A33 as clocked in the JeVois-A33 (issue 5, thesis camera)
A33_CORES = 4                  # quad-core Cortex-A7
#: Instructions per cycle of the Cortex-A7. A nominal 1.0: the core is in-order and can
#: dual-issue only some instruction pairs (ARM Cortex-A7 MPCore Technical Reference Manual),
#: so its IPC is below 2; no measured A33 value is built in.
#: Replace it with ``calibrate_ipc`` (``deckmark armcost calibrate``) from a camera measurement.
DEFAULT_IPC = 1.0

#: The 32-bit target's whole address space: no allocation can be larger.
ADDRESS_SPACE_BYTES = 2**32
MIB = 1024 * 1024


@dataclass(frozen=True)
class Budget:
    """What a frame must fit in: rate, memory, and the processor that runs it.

    Parameters
    ----------
    rate_hz : float
        Required frame rate, Hz (thesis camera: 48).
    memory_mb : float
        Memory available to the detector, MiB (JeVois A33: 256).
    clock_hz : float
        Core clock, Hz (A33: 1.35e9).
    cores : int
        Cores the detector's threads may use (A33: 4).
    ipc : float
        Instructions per cycle of one core (``DEFAULT_IPC``).
    """

    rate_hz: float = 48.0
    memory_mb: float = 256.0
    clock_hz: float = A33_CLOCK_HZ
    cores: int = A33_CORES
    ipc: float = DEFAULT_IPC

    def __post_init__(self) -> None:
        for name, most in _MOST.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0 \
                    or value > most:
                raise DeckmarkError(f"{value!r}; expected a positive number up to {most:g}", source="budget", field=name)
        if isinstance(self.cores, bool) or not isinstance(self.cores, int) or not 1 <= self.cores <= MAX_CORES:
            raise DeckmarkError(f"{self.cores!r}; expected a whole number >= 1, at most {MAX_CORES}", source="budget",
                                field="cores")


# far above any small camera's and far below what would make the model's figures meaningless
_MOST = {"rate_hz": 1e6, "memory_mb": 2.0**20, "clock_hz": 1e11, "ipc": 16.0}
MAX_CORES = 256


DEFAULT_BUDGET = Budget()

_QUANTITY = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z]+)\s*$")
_UNITS = {
    "hz": ("rate_hz", 1.0), "khz": ("rate_hz", 1e3),
    "mb": ("memory_mb", 1.0), "mib": ("memory_mb", 1.0), "gb": ("memory_mb", 1024.0), "gib": ("memory_mb", 1024.0),
    "kb": ("memory_mb", 1 / 1024), "kib": ("memory_mb", 1 / 1024),
    "mhz": ("clock_hz", 1e6), "ghz": ("clock_hz", 1e9),
    "cores": ("cores", 1), "core": ("cores", 1),
    "ipc": ("ipc", 1.0),
}


def parse_budget(text: str, *, base: Budget = DEFAULT_BUDGET, source: str = "--budget") -> Budget:
    """A budget from ``"48hz,256mb"``; items may also be ``1.2ghz``, ``2cores``, ``0.8ipc``.

    Memory units are binary (``mb`` = MiB, as the camera's 256 MB of RAM). A rate below
    1 kHz is given in ``hz``; items not given keep ``base``'s value.
    """
    values: dict[str, Any] = {}
    for item in str(text).split(","):
        if not item.strip():
            continue
        m = _QUANTITY.match(item)
        unit = m.group(2).lower() if m else None
        if m is None or unit not in _UNITS:
            raise DeckmarkError(f"{item.strip()!r}; expected items like 48hz, 256mb, 1.35ghz, 4cores, 1.0ipc",
                                source=source, field="budget")
        name, scale = _UNITS[unit]
        if name in values:
            raise DeckmarkError(f"{name} given twice", source=source, field="budget")
        value = float(m.group(1)) * scale
        if name == "cores":
            if value != int(value):
                raise DeckmarkError(f"{item.strip()!r}; cores must be a whole number", source=source, field="budget")
            value = int(value)
        values[name] = value
    if not values:
        raise DeckmarkError(f"{text!r} is empty; expected e.g. 48hz,256mb", source=source, field="budget")
    try:
        return dataclasses.replace(base, **values)
    except DeckmarkError as exc:
        raise DeckmarkError(exc.message, source=source, field=exc.field) from None


def emulated_time_s(critical_instructions: int, budget: Budget = DEFAULT_BUDGET) -> float:
    """Seconds on the A33: critical-path instructions / (IPC x clock)."""
    return critical_instructions / (budget.ipc * budget.clock_hz)


def calibrate_ipc(critical_instructions: float, measured_hz: float, clock_hz: float = A33_CLOCK_HZ) -> float:
    """The IPC that makes the model give ``measured_hz`` for a frame of ``critical_instructions``.

    From time = instructions / (IPC x clock) and time = 1 / rate:
    IPC = instructions x rate / clock.
    """
    if not measured_hz > 0 or not clock_hz > 0 or not critical_instructions > 0:
        raise DeckmarkError("measured rate, clock and instructions must be positive", source="calibrate",
                            field="measured_hz")
    return critical_instructions * measured_hz / clock_hz
