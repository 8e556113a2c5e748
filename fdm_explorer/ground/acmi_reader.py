"""Tacview ACMI 2.x text recordings read back: :func:`read_acmi`.

The format is the one :class:`~fdm_explorer.ground.acmi.AcmiRecorder` writes (see
:mod:`fdm_explorer.ground.acmi`) and other writers' ACMI 2.x text, plain or in Tacview's
``.zip.acmi`` archive: a ``FileType`` and a ``FileVersion`` header line, ``#<seconds>``
time frames, ``<id>,<property>=<value>,...`` statements (object ``0``: the recording's
global properties and events), ``-<id>`` removals; a comma escaped as ``\\,`` and a line
ending in a backslash continued on the next.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The first header line of every text ACMI file.
FILE_TYPE = "text/acmi/tacview"

#: Fields of ``T=`` by their count (Tacview's four forms).
_T_FIELDS = {
    3: ("lon", "lat", "alt"),
    5: ("lon", "lat", "alt", "u", "v"),
    6: ("lon", "lat", "alt", "roll", "pitch", "yaw"),
    9: ("lon", "lat", "alt", "roll", "pitch", "yaw", "u", "v", "heading"),
}


@dataclass
class AcmiObject:
    """One object of a recording: its properties (last values, unescaped text) and states.

    ``states``: ``(time_s, lon_deg, lat_deg, alt_m, roll_deg, pitch_deg, yaw_deg)`` per
    ``T=`` line, reference offsets added back; an empty field keeps the previous value (as
    in Tacview), a field never given is None.
    """

    props: dict[str, str] = field(default_factory=dict)
    states: list[
        tuple[
            float,
            float | None,
            float | None,
            float | None,
            float | None,
            float | None,
            float | None,
        ]
    ] = field(default_factory=list)
    first_s: float | None = None
    removed_s: float | None = None


def _split_props(text: str) -> list[str]:
    """Split at unescaped commas; ``\\,`` becomes a comma."""
    out, cur, i = [], [], 0
    while i < len(text):
        c = text[i]
        if c == "\\" and i + 1 < len(text) and text[i + 1] == ",":
            cur.append(",")
            i += 2
            continue
        if c == ",":
            out.append("".join(cur))
            cur = []
        else:
            cur.append(c)
        i += 1
    out.append("".join(cur))
    return out


def _read_text(path: Path) -> str:
    raw = path.read_bytes()
    if raw[:2] == b"PK":  # Tacview's .zip.acmi
        try:
            with zipfile.ZipFile(io.BytesIO(raw)) as zf:
                names = [n for n in zf.namelist() if not n.endswith("/")]
                if not names:
                    raise ValueError(f"ACMI {str(path)!r}: the zip archive is empty")
                raw = zf.read(names[0])
        except zipfile.BadZipFile as exc:
            raise ValueError(f"ACMI {str(path)!r}: not a readable zip archive ({exc})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"ACMI {str(path)!r} is not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None


def _lines(text: str) -> list[tuple[int, str]]:
    """Statements with their first line number: line ends normalised, a line ending in a
    backslash continued on the next (multi-line text)."""
    out: list[tuple[int, str]] = []
    buf: list[str] = []
    start = 0
    for n, line in enumerate(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"), 1):
        if not buf:
            start = n
        if line.endswith("\\") and not line.endswith("\\\\"):
            buf.append(line[:-1])
            continue
        buf.append(line)
        out.append((start, "\n".join(buf)))
        buf = []
    if buf:
        out.append((start, "\n".join(buf)))
    return out


def read_acmi(path: str | Path) -> dict[str, Any]:
    """Parse an ACMI 2.x text recording (or its ``.zip.acmi`` form).

    Returns ``{"header": {"FileType", "FileVersion"}, "global": {name: text},
    "frames": [time_s, ...], "events": [{"time_s", "type", "ids", "text"}],
    "objects": {id: AcmiObject}}``: ids as integers, times in seconds since
    ``ReferenceTime``, global properties and object texts unescaped. One-line
    ``ValueError`` for a file that is not ACMI text (``OSError`` if it cannot be read).
    """
    p = Path(path)
    text = _read_text(p)
    header: dict[str, str] = {}
    glob: dict[str, str] = {}
    frames: list[float] = []
    events: list[dict[str, Any]] = []
    objects: dict[int, AcmiObject] = {}
    raw_t: dict[int, list[float | None]] = {}
    now = 0.0
    for n, line in _lines(text):
        where = f"ACMI {str(p)!r} line {n}"
        if not line.strip() or line.startswith("//"):
            continue
        if len(header) < 2:
            _header_line(line, header, where)
            continue
        if line.startswith("#"):
            try:
                now = float(line[1:])
            except ValueError:
                raise ValueError(f"{where}: bad time frame {line!r}") from None
            frames.append(now)
            continue
        if line.startswith("-"):
            oid = _object_id(line[1:], where)
            objects.setdefault(oid, AcmiObject(first_s=now)).removed_s = now
            continue
        head, *props = _split_props(line)
        oid = _object_id(head, where)
        if oid == 0:
            for prop in props:
                key, _, value = prop.partition("=")
                if key == "Event":
                    kind, *rest = value.split("|")
                    events.append(
                        {
                            "time_s": now,
                            "type": kind,
                            "ids": [_object_id(x, where) for x in rest[:-1] if x],
                            "text": rest[-1] if rest else "",
                        }
                    )
                else:
                    glob[key] = value
            continue
        obj = objects.setdefault(oid, AcmiObject(first_s=now))
        for prop in props:
            key, eq, value = prop.partition("=")
            if not eq:
                raise ValueError(f"{where}: property {prop!r} has no '='")
            if key == "T":
                obj.states.append(
                    (now, *_transform(value, raw_t.setdefault(oid, [None] * 6), where))
                )
            else:
                obj.props[key] = value
    if len(header) < 2:
        raise ValueError(
            f"ACMI {str(p)!r}: no 'FileType=' / 'FileVersion=' header (not a text ACMI file)"
        )
    ref_lon = float(glob.get("ReferenceLongitude", 0.0))
    ref_lat = float(glob.get("ReferenceLatitude", 0.0))
    for obj in objects.values():
        obj.states = [
            (
                t,
                None if lon is None else lon + ref_lon,
                None if lat is None else lat + ref_lat,
                alt,
                roll,
                pitch,
                yaw,
            )
            for t, lon, lat, alt, roll, pitch, yaw in obj.states
        ]
    return {
        "header": header,
        "global": glob,
        "frames": frames,
        "events": events,
        "objects": objects,
    }


def _header_line(line: str, header: dict[str, str], where: str) -> None:
    """The next header line (``FileType``, then ``FileVersion``) into ``header``; one-line
    ``ValueError`` for anything else or a type or version not read."""
    key, eq, value = line.partition("=")
    want = "FileType" if not header else "FileVersion"
    if key.strip() != want or not eq:
        raise ValueError(
            f"{where}: expected the header line '{want}=...' of a text "
            f"ACMI file, found {line[:60]!r}"
        )
    header[want] = value.strip()
    if want == "FileType" and header[want] != FILE_TYPE:
        raise ValueError(f"{where}: FileType={header[want]!r}, expected {FILE_TYPE!r}")
    if want == "FileVersion" and not header[want].startswith("2."):
        raise ValueError(f"{where}: FileVersion={header[want]!r}, only 2.x is read")


def _object_id(text: str, where: str) -> int:
    try:
        return int(text.strip(), 16)
    except ValueError:
        raise ValueError(f"{where}: bad object id {text!r} (hexadecimal expected)") from None


#: ``(lon, lat, alt, roll, pitch, yaw)``, None where not yet given.
_Six = tuple[float | None, float | None, float | None, float | None, float | None, float | None]


def _transform(value: str, last: list[float | None], where: str) -> _Six:
    """``(lon, lat, alt, roll, pitch, yaw)`` of a ``T=`` value; ``last`` holds the previous
    values (updated), which empty fields keep."""
    fields = value.split("|")
    names = _T_FIELDS.get(len(fields))
    if names is None:
        raise ValueError(f"{where}: T={value!r} has {len(fields)} fields (3, 5, 6 or 9 expected)")
    slots = ("lon", "lat", "alt", "roll", "pitch", "yaw")
    for name, text in zip(names, fields, strict=True):
        if name in slots and text.strip():
            try:
                last[slots.index(name)] = float(text)
            except ValueError:
                raise ValueError(f"{where}: T field {name} = {text!r} is not a number") from None
    lon, lat, alt, roll, pitch, yaw = last
    return lon, lat, alt, roll, pitch, yaw
