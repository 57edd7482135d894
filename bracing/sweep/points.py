"""Sweep points and grids: one (brace position, target centre, payload) per simulation.

A :class:`SweepPoint` has a stable key (rounded to 1 mm and 1 g) that identifies its row in the
store; :func:`grid` builds every combination of three axes and :func:`paper_grid` is the paper's
17 x 3 x 7 = 357 points (Sec. 4). The ``parse_*`` functions turn command-line strings into these
axes and check a Dask scheduler address.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bracing import paper
from bracing.errors import InvalidParameter

#: Decimals of the coordinates in a point's key: 1 mm for positions, 1 g for payloads.
KEY_DECIMALS = 3


def _key_number(x: float) -> str:
    return f"{round(x, KEY_DECIMALS) + 0.0:.{KEY_DECIMALS}f}"  # + 0.0 turns -0.0 into 0.0


def _finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(f"`{name}` must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InvalidParameter(f"`{name}` must be finite, got {value!r}")
    return x


@dataclass(frozen=True)
class SweepPoint:
    """One simulation of a sweep.

    Attributes:
        yd2_m: horizontal position y of the brace point on the bracing surface [m].
        center_m: centre (yc, zc) of the hand's target trajectory [m].
        payload_kg: mass carried at the hand [kg], >= 0.
    """

    yd2_m: float
    center_m: tuple[float, float]
    payload_kg: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "yd2_m", _finite("yd2_m", self.yd2_m))
        try:
            yc, zc = self.center_m
        except (TypeError, ValueError):
            raise InvalidParameter(
                f"`center_m` must be a pair (yc, zc) in m, got {self.center_m!r}"
            ) from None
        object.__setattr__(self, "center_m", (_finite("yc", yc), _finite("zc", zc)))
        payload = _finite("payload_kg", self.payload_kg)
        if payload < 0.0:
            raise InvalidParameter(f"`payload_kg` must be >= 0 kg, got {payload:g}")
        object.__setattr__(self, "payload_kg", payload)

    @property
    def key(self) -> str:
        """Stable identity, rounded to 1 mm and 1 g: ``"yd2=0.450|yc=0.900|zc=0.500|m=0.200"``."""
        yc, zc = self.center_m
        return (
            f"yd2={_key_number(self.yd2_m)}|yc={_key_number(yc)}"
            f"|zc={_key_number(zc)}|m={_key_number(self.payload_kg)}"
        )

    def overrides(self) -> list[str]:
        """The scenario overrides that make the point, as the paper's sweep sets it (Sec. 4.6):
        the first brace starts at and holds y_d2 on the floor, the target circle and the hand's
        start at the centre (y_c, z_c), the payload M."""
        y, (yc, zc), m = self.yd2_m, self.center_m, self.payload_kg
        return [f"braces.0.initial_m=[{y},0.0]", f"braces.0.target_m=[{y},0.0]",
                f"target.center_m=[{yc},{zc}]", f"hand.initial_m=[{yc},{zc}]", f"payload_kg={m}"]

    def to_dict(self) -> dict[str, Any]:
        """The point as the store's leading columns: key, yd2_m, yc_m, zc_m [m], payload_kg [kg]."""
        yc, zc = self.center_m
        return {
            "key": self.key,
            "yd2_m": self.yd2_m,
            "yc_m": yc,
            "zc_m": zc,
            "payload_kg": self.payload_kg,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepPoint:
        """Inverse of :meth:`to_dict`; also accepts ``center_m`` instead of ``yc_m``/``zc_m`` and
        numbers as strings (a CSV row). A ``key`` entry, when present, must match the point."""
        try:
            center = data["center_m"] if "center_m" in data else (data["yc_m"], data["zc_m"])
            point = cls(data["yd2_m"], tuple(center), data["payload_kg"])
        except KeyError as exc:
            raise InvalidParameter(
                f"a sweep point needs yd2_m, yc_m and zc_m (or center_m), payload_kg; "
                f"{exc.args[0]!r} is missing"
            ) from None
        if "key" in data and data["key"] != point.key:
            raise InvalidParameter(f"key {data['key']!r} does not match the point {point.key!r}")
        return point


def grid(
    yd2_values: Iterable[float],
    centers: Iterable[tuple[float, float]],
    payloads: Iterable[float],
) -> list[SweepPoint]:
    """Every combination, ordered by centre, then payload, then brace position (innermost).

    Args:
        yd2_values: brace positions yd2 [m].
        centers: target centres (yc, zc) [m].
        payloads: payloads [kg], each >= 0.

    Raises:
        InvalidParameter: an axis is empty, a value is invalid, or two points share a key
            (values closer than the key's 1 mm / 1 g resolution).
    """
    ys, cs, ms = list(yd2_values), list(centers), list(payloads)
    for name, values in (("yd2_values", ys), ("centers", cs), ("payloads", ms)):
        if not values:
            raise InvalidParameter(f"`{name}` must not be empty")
    points = [SweepPoint(y, c, m) for c in cs for m in ms for y in ys]
    _check_unique(points)
    return points


def _check_unique(points: Sequence[SweepPoint]) -> None:
    seen: set[str] = set()
    for p in points:
        if p.key in seen:
            raise InvalidParameter(
                f"two sweep points share the key {p.key!r}; values must differ by at least "
                f"1 mm (positions) and 1 g (payloads)"
            )
        seen.add(p.key)


#: The paper's brace positions yd2: 0.20 to 1.00 m in steps of 0.05 m (17 values).
PAPER_YD2_M: tuple[float, ...] = paper.YD2_M
#: The paper's target centres A, B, C (yc, zc) [m].
PAPER_CENTERS_M: tuple[tuple[float, float], ...] = tuple(paper.CENTERS.values())
#: The paper's payloads: 0 to 1.2 kg in steps of 0.2 kg (7 values).
PAPER_PAYLOADS_KG: tuple[float, ...] = paper.PAYLOADS_KG


def paper_grid() -> list[SweepPoint]:
    """The paper's 357 points: 17 brace positions x centres A, B, C x 7 payloads."""
    return grid(PAPER_YD2_M, PAPER_CENTERS_M, PAPER_PAYLOADS_KG)


# --------------------------------------------------------------------------------------------
# Parsing of command-line values

#: Largest number of values a range string may expand to.
MAX_RANGE_VALUES = 100_000


def _number(text: str, name: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InvalidParameter(f"{name}: {what} {text.strip()!r} is not a number") from None
    if not math.isfinite(x):
        raise InvalidParameter(f"{name}: {what} must be finite, got {text.strip()!r}")
    return x


def parse_values(
    text: str, *, name: str = "values", minimum: float | None = None
) -> tuple[float, ...]:
    """Values from ``"START:STOP:STEP"`` (inclusive STOP) or ``"A,B,C"`` or ``"A"``.

    A range includes STOP when it lies on the grid up to float noise (``"0.2:1.0:0.05"`` gives 17
    values); the values are rounded to 12 decimals so that ``0.2 + 3 * 0.05`` reads as ``0.35``.

    Args:
        text: the string a user wrote.
        name: the flag or field named in error messages, e.g. ``"--yd2"``.
        minimum: smallest allowed value, if any.

    Raises:
        InvalidParameter: with a one-line message naming ``name`` and the allowed forms.
    """
    forms = "expected START:STOP:STEP (STOP included) or a comma-separated list like 0.2,0.4"
    text = text.strip()
    if not text:
        raise InvalidParameter(f"{name}: empty value; {forms}")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise InvalidParameter(f"{name}: {text!r} is not a range; {forms}")
        start, stop, step = (
            _number(p, name, w) for p, w in zip(parts, ("start", "stop", "step"), strict=True)
        )
        if step <= 0.0:
            raise InvalidParameter(f"{name}: the step must be > 0, got {parts[2].strip()!r}")
        if stop < start:
            raise InvalidParameter(f"{name}: the stop {stop:g} is below the start {start:g}")
        ratio = (stop - start) / step
        count = math.floor(ratio + 1e-9 * max(1.0, ratio)) + 1
        if count > MAX_RANGE_VALUES:
            raise InvalidParameter(
                f"{name}: {text!r} gives {count} values, at most {MAX_RANGE_VALUES} are allowed"
            )
        values = tuple(round(start + i * step, 12) + 0.0 for i in range(count))
    else:
        parts = text.split(",")
        if any(not p.strip() for p in parts):
            raise InvalidParameter(f"{name}: {text!r} has an empty item; {forms}")
        values = tuple(_number(p, name, "value") for p in parts)
        if len(set(values)) != len(values):
            raise InvalidParameter(f"{name}: {text!r} repeats a value")
    if minimum is not None and min(values) < minimum:
        raise InvalidParameter(f"{name}: values must be >= {minimum:g}, got {min(values):g}")
    return values


def parse_centers(text: str, *, name: str = "centers") -> tuple[tuple[float, float], ...]:
    """Target centres from ``"YC,ZC;YC,ZC"`` [m], e.g. ``"0.8,0.5;0.9,0.5"``.

    Raises:
        InvalidParameter: with a one-line message naming ``name`` and the allowed form.
    """
    form = "expected YC,ZC pairs in m separated by ';', like 0.8,0.5;0.9,0.5"
    items = [s.strip() for s in text.strip().split(";")]
    if not text.strip() or any(not s for s in items):
        raise InvalidParameter(f"{name}: {text!r} has an empty centre; {form}")
    centers = []
    for item in items:
        parts = item.split(",")
        if len(parts) != 2:
            raise InvalidParameter(f"{name}: {item!r} is not a YC,ZC pair; {form}")
        centers.append((_number(parts[0], name, "yc"), _number(parts[1], name, "zc")))
    if len(set(centers)) != len(centers):
        raise InvalidParameter(f"{name}: {text!r} repeats a centre")
    return tuple(centers)


_SCHEDULER = re.compile(
    r"(?:tcp://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):(\d{1,5})"
)


def parse_scheduler(address: str, *, name: str = "scheduler") -> str:
    """Check a Dask scheduler address and return it as ``tcp://HOST:PORT``.

    Accepts ``tcp://HOST:PORT`` and, as Dask does, ``HOST:PORT`` (HOST a name, IPv4 or [IPv6]).

    Raises:
        InvalidParameter: the address has another form or the port is not in 1..65535.
    """
    address = address.strip()
    match = _SCHEDULER.fullmatch(address)
    if match is None or not 1 <= int(match.group(2)) <= 65535:
        raise InvalidParameter(
            f"{name}: {address!r} is not a scheduler address; expected HOST:PORT or "
            f"tcp://HOST:PORT with PORT in 1..65535, like 127.0.0.1:8786"
        )
    return f"tcp://{match.group(1)}:{int(match.group(2))}"
