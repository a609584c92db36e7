"""
A family of simulated rigs: ranges around a base rig, drawn reproducibly.

A family file (``config/rig_family.yaml``) is a plain YAML mapping::

    families:
      pma-bench-v1:                  # the base rig's name (its ``name`` parameter)
        rig: rig_nominal.yaml        # the base rig file, relative to this file
        vary:
          - keys: [plant.F1]         # rig parameters by their file keys
            scale: [0.8, 1.2]        # a factor on the base value, uniform
          - keys: [plant.load]
            value: [0.0, 2.0]        # the value itself, uniform

Every entry of ``vary`` draws one number in its range and applies it to all
its ``keys`` (one factor for all the coefficients of one physical
quantity keeps the muscle's pieces continuous).  Keys are the rig file's own
(``plant.*``, ``valve.*``, ``sensor.*``), so a family works for any plant
kind whose file has them; they are checked against the base rig when the
family is loaded.  Each draw also gets its own sensor-noise ``seed``.

The ``n`` draws of a seed are a Latin hypercube over the ranges (each range cut
in ``n`` equal slices, one draw in each), so the tuner's few rigs still span
every range; the tuner's seed and the benchmark's give different rigs.

A family may also name ``corners``: rigs at given ends of its ranges, which a
few random draws rarely reach together (e.g. the weakest, heaviest muscle on
the slowest valve), for the robust tuning to see (``pma-epsmc tune --family
--corners``; the benchmark draws only)::

        corners:
          - at: [1, 0, 1, 1, 1, 1, 1]  # each vary entry's place in its range, 0 low, 1 high
            what: weak, stiff, heavy muscle on the slowest valve
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import numpy as np
import yaml

from pma_epsmc.params.files import dotted
from pma_epsmc.sim.rig import RigParams

#: Keys a family may not vary: the draw sets them.
_DRAWN = ("seed", "name")


@dataclass(frozen=True)
class Variation:
    """One number drawn uniformly in ``[lo, hi]``: a factor on its keys' base values, or them."""

    keys: tuple[str, ...]
    lo: float
    hi: float
    relative: bool
    what: str = ""


@dataclass(frozen=True)
class Corner:
    """A rig at given places of a family's ranges: one per variation, 0 = low end, 1 = high."""

    at: tuple[float, ...]
    what: str = ""


@dataclass(frozen=True)
class Family:
    """A base rig and the ranges its parameters are drawn from."""

    name: str
    base: RigParams
    variations: tuple[Variation, ...]
    source: str = ""
    corners: tuple[Corner, ...] = ()

    def __post_init__(self) -> None:
        base = dotted(self.base.to_mapping())
        for v in self.variations:
            if not v.keys:
                raise ValueError(f"family {self.name}: a variation without keys")
            if not v.lo <= v.hi:
                raise ValueError(f"family {self.name}: range [{v.lo}, {v.hi}] of {v.keys}")
            for key in v.keys:
                if key in _DRAWN:
                    raise ValueError(f"family {self.name}: {key} is set by each draw")
                value = base.get(key)
                if isinstance(value, bool) or not isinstance(value, float):
                    raise ValueError(
                        f"family {self.name}: {key} is not a float parameter of its base rig"
                        f" {self.base.name} ({self.base.plant_kind})"
                    )
        for c in self.corners:
            if len(c.at) != len(self.variations) or not all(0.0 <= u <= 1.0 for u in c.at):
                raise ValueError(f"family {self.name}: a corner needs one place in [0, 1] "
                                 f"per variation ({len(self.variations)}), got {c.at}")

    def _at(self, unit: Any) -> dict[str, Any]:
        """Return the flat file keys' values at ``unit`` (one place in [0, 1] per variation)."""
        base = dotted(self.base.to_mapping())
        values: dict[str, Any] = {}
        for v, u in zip(self.variations, unit):
            x = float(v.lo + u * (v.hi - v.lo))
            values.update({k: base[k] * x if v.relative else x for k in v.keys})
        return values

    def values(self, n: int, seed: int) -> list[dict[str, Any]]:
        """
        Return what each of ``n`` draws of ``seed`` sets: ``{key: value}``, its seed and name.

        The draws are a Latin hypercube over the variations (``scipy.stats.qmc``):
        each of the ``n`` equal slices of every range holds exactly one draw, so
        a few rigs (the tuner's 8) still reach both ends of every range.
        """
        from scipy.stats import qmc  # here: importing scipy.stats takes a second

        if n < 1:
            raise ValueError("draw at least one rig")
        rng = np.random.default_rng(seed)
        unit = qmc.LatinHypercube(d=max(1, len(self.variations)), seed=rng).random(n)
        noise_seeds = rng.integers(0, 2**31 - 1, size=n)
        return [{**self._at(unit[i]), "seed": int(noise_seeds[i]), "name": f"{self.name}#{i}"}
                for i in range(n)]

    def corner_values(self, seed: int) -> list[dict[str, Any]]:
        """Return what each corner sets, as :meth:`values` does; ``seed`` seeds their noise."""
        noise_seeds = np.random.default_rng((seed, 1)).integers(
            0, 2**31 - 1, size=len(self.corners))
        return [{**self._at(c.at), "seed": int(s), "name": f"{self.name}:corner{i}"}
                for i, (c, s) in enumerate(zip(self.corners, noise_seeds))]

    def draw(self, n: int, seed: int) -> list[RigParams]:
        """Return ``n`` draws of ``seed`` as validated rig parameters."""
        return [self.rig(values) for values in self.values(n, seed)]

    def corner_rigs(self, seed: int) -> list[RigParams]:
        """Return the corners as validated rig parameters (``seed``: their sensor noise)."""
        return [self.rig(values) for values in self.corner_values(seed)]

    def rig(self, values: Mapping[str, Any]) -> RigParams:
        """Return the base rig with ``values`` (flat file keys) set, validated."""
        mapping = self.base.to_mapping()
        for key, value in values.items():
            *path, last = key.split(".")
            node = mapping
            for part in path:
                node = node[part]
            node[last] = value
        return RigParams.from_mapping(mapping)


def _variation(entry: Any, where: str) -> Variation:
    if not isinstance(entry, Mapping):
        raise ValueError(f"{where}: each entry of vary is a mapping")
    unknown = set(entry) - {"keys", "scale", "value", "what"}
    kinds = [k for k in ("scale", "value") if k in entry]
    if unknown or len(kinds) != 1:
        raise ValueError(f"{where}: an entry has keys, one of scale or value, and what")
    keys, bounds = entry.get("keys"), entry[kinds[0]]
    if isinstance(keys, str):
        keys = [keys]
    if not (isinstance(keys, list) and all(isinstance(k, str) for k in keys)):
        raise ValueError(f"{where}: keys must be a list of rig parameter names")
    if not (isinstance(bounds, list) and len(bounds) == 2
            and all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in bounds)):
        raise ValueError(f"{where}: {kinds[0]} must be [low, high]")
    return Variation(tuple(keys), float(bounds[0]), float(bounds[1]), kinds[0] == "scale",
                     str(entry.get("what", "")))


def _corner(entry: Any, where: str) -> Corner:
    if not (isinstance(entry, Mapping) and set(entry) <= {"at", "what"}
            and isinstance(entry.get("at"), list)
            and all(isinstance(u, (int, float)) and not isinstance(u, bool)
                    for u in entry["at"])):
        raise ValueError(f"{where}: each corner is a mapping with at: [places] and what")
    return Corner(tuple(float(u) for u in entry["at"]), str(entry.get("what", "")))


def load_family(path: Union[str, Path], rig: Optional[RigParams] = None) -> Family:
    """
    Load a family from ``path``: the file's first, or the one named after ``rig``.

    With ``rig`` (e.g. ``--plant FILE``) that rig is the base and the family
    is the entry named ``rig.name``; without it the first entry's ``rig``
    file is the base.  An entry is read only when used, so a family whose
    rig file is not there yet does not stop the others.
    """
    path = Path(path)
    doc = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    families = doc.get("families") if isinstance(doc, Mapping) else None
    if not isinstance(families, Mapping) or not families:
        raise ValueError(f"{path}: no 'families' mapping")
    name = next(iter(families)) if rig is None else rig.name
    entry = families.get(name)
    if not isinstance(entry, Mapping):
        raise ValueError(f"{path}: no family for rig {name!r} (has: {', '.join(families)})")
    where = f"{path}: {name}"
    if rig is None:
        if not isinstance(entry.get("rig"), str):
            raise ValueError(f"{where}: 'rig' must name the base rig file")
        rig = RigParams.load(path.parent / entry["rig"])
        if rig.name != name:
            raise ValueError(f"{where}: its rig file is named {rig.name!r}")
    vary = entry.get("vary") or []
    if not isinstance(vary, list):
        raise ValueError(f"{where}: 'vary' must be a list")
    corners = entry.get("corners") or []
    if not isinstance(corners, list):
        raise ValueError(f"{where}: 'corners' must be a list")
    return Family(name, rig, tuple(_variation(v, where) for v in vary), str(path),
                  tuple(_corner(c, where) for c in corners))
