"""Road specifications of the command line (``bump:height=0.05,length=0.2,speed=2.5``) and road CSV files.

SPEC is ``KIND:key=value,...`` with values in SI or with units (``50mm``, ``20 m/s``):

- ``step:height=H[,ramp=5ms][,start=0]``
- ``bump:height=A,length=L,speed=V[,start=0]``
- ``sine:amplitude=A,frequency=F[,duration=5][,fade=0.5]``
- ``iso8608:class=C,speed=V,length=L,seed=N[,components=300][,fade=1]`` (sampled once on a cubic spline;
  the car may be simulated up to the road's end, length / speed)
- ``file:PATH[,speed=V]``: a text file with a ``time`` or ``distance`` column and a ``height`` column
  (units in the header, ``height [mm]``; SI without), in any layout rig files may have; distance needs
  ``speed``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shockid.core.errors import InputError
from shockid.vehicle.road import ISO8608_COMPONENTS, Bump, Road, SampledProfile, Step, iso8608, sine
from shockid.core.units import parse_quantity, unit_factor

# kind -> {key: dimension}, required keys
_KEYS = {
    "step": ({"height": "length", "ramp": "time", "start": "time"}, ("height",)),
    "bump": ({"height": "length", "length": "length", "speed": "velocity", "start": "time"},
             ("height", "length", "speed")),
    "sine": ({"amplitude": "length", "frequency": "frequency", "duration": "time", "fade": "time"},
             ("amplitude", "frequency")),
    "iso8608": ({"class": "text", "speed": "velocity", "length": "length", "seed": "integer",
                 "components": "integer", "fade": "time"}, ("class", "speed", "length", "seed")),
}


def _parse_items(kind: str, text: str) -> dict:
    dimensions, required = _KEYS[kind]
    values = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        if "=" not in item:
            raise InputError(f"--road {kind}: expected key=value, got '{item}'")
        key, raw = (s.strip() for s in item.split("=", 1))
        if key not in dimensions:
            raise InputError(f"--road {kind}: unknown key '{key}' (known: {', '.join(dimensions)})")
        dimension = dimensions[key]
        if dimension == "text":
            values[key] = raw
        elif dimension == "integer":
            try:
                values[key] = int(raw)
            except ValueError:
                raise InputError(f"--road {kind}: {key} must be an integer, got '{raw}'") from None
        else:
            values[key] = parse_quantity(raw, dimension, f"--road {kind} {key}")
    missing = [k for k in required if k not in values]
    if missing:
        raise InputError(f"--road {kind}: missing {', '.join(missing)} (e.g. {example(kind)})")
    return values


def example(kind: str) -> str:
    return {"step": "step:height=0.05", "bump": "bump:height=0.05,length=0.2,speed=2.5",
            "sine": "sine:amplitude=0.01,frequency=1.5",
            "iso8608": "iso8608:class=C,speed=20,length=500,seed=1", "file": "file:road.csv,speed=10"}[kind]


def parse_road(spec: str) -> Road:
    """The :class:`shockid.vehicle.road.Road` of a command-line SPEC."""
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "file":
        path, _, options = rest.partition(",speed=")
        speed = parse_quantity(options, "velocity", "--road file speed") if options else None
        if speed is not None and not speed > 0:
            raise InputError(f"--road file speed = {speed:g} m/s must be positive")
        return read_road_csv(path.strip(), speed)
    if kind not in _KEYS:
        raise InputError(f"--road: unknown road '{kind}' (choose step, bump, sine, iso8608 or file; "
                         f"e.g. {example('bump')})")
    v = _parse_items(kind, rest)
    if kind == "step":
        return Step(v["height"], v.get("ramp", 5e-3), v.get("start", 0.0))
    if kind == "bump":
        return Bump(v["height"], v["length"], v["speed"], v.get("start", 0.0))
    if kind == "sine":
        return sine(v["amplitude"], v["frequency"], v.get("duration", 5.0), v.get("fade", 0.5))
    return iso8608(v["class"], v["speed"], v["length"], v["seed"], v.get("components", ISO8608_COMPONENTS),
                   v.get("fade", 1.0))


def _column(parsed: list[tuple[str, str | None]], word: str) -> int | None:
    return next((i for i, (name, _) in enumerate(parsed) if name.startswith(word)), None)


def read_road_csv(path: str | Path, speed: float | None = None) -> SampledProfile:
    """A road profile from a text file: a ``time`` [s] or ``distance`` [m] column and a ``height`` [m]
    column, units in the header or a units row; any layout the rig-file reader takes
    (:mod:`shockid.rigdata.text`: commas, tabs, semicolons with decimal commas, whitespace)."""
    from shockid.rigdata.columns import canonical_unit, parse_header
    from shockid.rigdata.text import parse_table

    path = Path(path)
    table = parse_table(path)
    parsed = parse_header(table.labels, table.units_row) if table.labels is not None else []
    i_time, i_dist, i_height = (_column(parsed, word) for word in ("time", "distance", "height"))
    if i_height is None or (i_time is None and i_dist is None):
        found = ", ".join(table.labels) if table.labels is not None else f"{table.n_fields} unnamed columns"
        raise InputError(f"{path}: expected a 'time' or 'distance' column and a 'height' column, found {found}")
    if len(table.rows) < 2:
        raise InputError(f"{path}: a road file needs a header and at least two rows")
    if i_time is None and speed is None:
        raise InputError(f"{path}: the profile is given over distance; add the speed (file:{path},speed=10)")

    def si(index: int, dimension: str) -> np.ndarray:
        unit = parsed[index][1]
        try:
            factor = unit_factor(canonical_unit(unit), dimension) if unit else 1.0
        except InputError as err:
            raise InputError(f"{path}: column '{table.labels[index].strip()}': {err}") from None
        return table.numbers(index) * factor

    times = si(i_time, "time") if i_time is not None else si(i_dist, "length") / speed
    heights = si(i_height, "length")
    try:
        return SampledProfile(times - times[0], heights)
    except InputError as err:
        raise InputError(f"{path}: {err}") from None
