"""Road specifications of the command line (``bump:height=0.05,length=0.2,speed=2.5``) and road CSV files.

SPEC is ``KIND:key=value,...`` with values in SI or with units (``50mm``, ``20 m/s``):

- ``step:height=H[,ramp=5ms][,start=0]``
- ``bump:height=A,length=L,speed=V[,start=0]``
- ``sine:amplitude=A,frequency=F[,duration=5][,fade=0.5]``
- ``iso8608:class=C,speed=V,length=L,seed=N[,components=100][,fade=1]``
- ``file:PATH[,speed=V]``: a CSV with a ``time`` or ``distance`` column and a ``height`` column
  (units in the header, ``height [mm]``; SI without); distance needs ``speed``.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from .errors import InputError
from .road import ISO8608_COMPONENTS, Bump, Road, SampledProfile, Step, iso8608, sine
from .units import parse_quantity, unit_factor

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
_HEADER = re.compile(r"^\s*([^\[\(]*?)\s*(?:[\[\(]\s*([^\]\)]*)\s*[\]\)])?\s*$")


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
    """The :class:`shockid.road.Road` of a command-line SPEC."""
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


def _column(header: list[str], word: str):
    for i, name in enumerate(header):
        label, unit = _HEADER.match(name).groups()
        if label.strip().lower().startswith(word):
            return i, (unit or "").strip()
    return None, None


def read_road_csv(path: str | Path, speed: float | None = None) -> SampledProfile:
    """A road profile from a CSV file: ``time`` or ``distance`` column and ``height`` column."""
    path = Path(path)
    try:
        rows = list(csv.reader(path.read_text().splitlines()))
    except OSError as err:
        raise InputError(f"{path}: cannot read road file ({err.strerror})") from None
    rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 3:
        raise InputError(f"{path}: a road file needs a header and at least two rows")
    header = rows[0]
    i_time, time_unit = _column(header, "time")
    i_dist, dist_unit = _column(header, "distance")
    i_height, height_unit = _column(header, "height")
    if i_height is None or (i_time is None and i_dist is None):
        raise InputError(f"{path}: expected a 'time' or 'distance' column and a 'height' column, "
                         f"found {', '.join(header)}")
    if i_time is None and speed is None:
        raise InputError(f"{path}: the profile is given over distance; add the speed (file:{path},speed=10)")
    i_x, x_unit, dimension = (i_time, time_unit, "time") if i_time is not None else (i_dist, dist_unit, "length")
    try:
        data = np.array([[float(r[i_x]), float(r[i_height])] for r in rows[1:]])
    except (ValueError, IndexError):
        raise InputError(f"{path}: every row needs numbers in columns '{header[i_x]}' and '{header[i_height]}'") \
            from None
    x = data[:, 0] * (unit_factor(x_unit, dimension) if x_unit else 1.0)
    height = data[:, 1] * (unit_factor(height_unit, "length") if height_unit else 1.0)
    times = x if dimension == "time" else x / speed
    try:
        return SampledProfile(times - times[0], height)
    except InputError as err:
        raise InputError(f"{path}: {err}") from None
