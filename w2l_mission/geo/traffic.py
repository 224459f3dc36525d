"""Vessel traffic as a graded surfacing risk (docs/DESIGN.md, "Traffic: a graded surfacing risk").

A surfaced AUV is a small, low object that ships do not see on radar; the risk of a surfacing grows with the
traffic where it happens. `[map.traffic]` gives the density of vessels per cell in one of two ways:

- a **density raster** (`raster`, any CRS, reprojected onto the grid with rasterio, averaged): vessels per
  km2 at any one time, after multiplying by `scale` (e.g. 1 / 730 for EMODnet's hours per km2 per month);
- **AIS positions** (`ais`): the US archive's CSV (MarineCadastre / AccessAIS: MMSI, BaseDateTime, LAT, LON,
  ...; also its snake_case export mmsi, base_date_time, longitude, latitude) or NMEA AIVDM/AIVDO sentences
  decoded with pyais (position reports, message types 1, 2, 3, 18, 19, 27), told apart by their content
  (a `.nm4`, `.txt` or `.log` may be either; gzip and a zip of one file are unpacked). Counted as **vessel-hours**
  over the window [start, end): each report stands for the time until the same vessel's next report, at
  most `MAX_REPORT_GAP_S` (a longer gap is a vessel out of range, not one sitting still), in the cell of the
  report; divided by the window's hours and the cell's area, vessels per km2 at any one time. Time, not
  report counts: a class A vessel reports every 2-10 s under way, a class B every 30 s, the archive once a
  minute, and a cell should not look busier because its vessels talk more.

NMEA carries no date, so each sentence's time is read from its NMEA 4.10 tag block, `\\c:UNIX_SECONDS*hh\\`
before the `!AIVDM` (as shore stations, gpsd and AIS-catcher write logs), or the USCG NAIS log's UNIX time
after its checksum (`...,0*28,d-109,...,1325394060`), or the Gatehouse `$PGHP` wrapper before it; a sentence
with none is an error, since its place in the window is unknown, and so is a tag-block time that counts from
the receiver's start (`c:0002780328`) unless the mission gives its epoch. Lines that are not AIS (comments,
other talkers) are skipped and counted, and so are sentences that fail their checksum; a file with more of
those than `max_failed_share` is refused.

The density D (vessels per m2) becomes the probability that one surfacing fails by collision with a Poisson
encounter model: a vessel within `encounter_m` (r) of the vehicle during the T seconds it is at or near the
surface (`gps_fix_hold_s + surface_time_s`) counts as a collision; vessels move at `vessel_speed_m_s` (v), so
they sweep 2 r v m2 per second past it and

    p = 1 - exp(-D * 2 r v * T).

No-surface zones stay and mean p = 1 (their own cause); `surfacing_risk` is the traffic's p per cell.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import re
import zipfile
import zlib
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from w2l_mission.errors import W2LError, input_error

# a report stands for the time until the vessel's next one, at most this: AIS class A under way reports
# every 2-10 s, at anchor every 3 min, class B every 30 s to 3 min, the US archive once a minute
MAX_REPORT_GAP_S = 600.0
POSITION_TYPES = (1, 2, 3, 18, 19, 27)
# the US archive's column names, legacy (2015-2023) first, then its snake_case export
CSV_COLUMNS = {"mmsi": ("MMSI", "mmsi"), "time": ("BaseDateTime", "base_date_time"),
               "lat": ("LAT", "latitude"), "lon": ("LON", "longitude")}


@dataclass(frozen=True)
class Positions:
    """AIS position reports: MMSI, UNIX time (s), lon, lat (degrees, WGS 84)."""

    mmsi: np.ndarray
    time: np.ndarray
    lon: np.ndarray
    lat: np.ndarray

    @staticmethod
    def concat(parts: list["Positions"]) -> "Positions":
        return Positions(*(np.concatenate([getattr(p, k) for p in parts]) for k in ("mmsi", "time", "lon", "lat")))


@dataclass(frozen=True)
class TrafficLayer:
    """Per grid cell: the vessel density (vessels per km2) and the probability that a surfacing there fails."""

    density: np.ndarray
    risk: np.ndarray
    source: str          # what it was computed from, for the report and the picture

    def on_water(self, classes) -> tuple[float, float, float]:
        """(the largest density, the largest risk, the share of the water with traffic) over the WATER cells: a
        no-surface zone's risk is 1 whatever ships anchor there, so its traffic says nothing."""
        from w2l_mission.geo.grid import WATER

        water = np.asarray(classes) == WATER
        if not water.any():
            return 0.0, 0.0, 0.0
        return (float(self.density[water].max()), float(self.risk[water].max()),
                float(np.mean(self.risk[water] > 0)))

    def cells_with_traffic(self, classes) -> tuple[int, int]:
        """(water cells with a risk above 0, water cells): the count behind `on_water`'s share."""
        from w2l_mission.geo.grid import WATER

        water = np.asarray(classes) == WATER
        return int(np.count_nonzero(self.risk[water] > 0)), int(np.count_nonzero(water))


def _fail(where: str, message: str) -> W2LError:
    return input_error(None, where, message)


@dataclass(frozen=True)
class AisRead:
    """One AIS file as read: its position reports, and what its lines were (for the report and the checks)."""

    positions: Positions
    kind: str               # "NMEA" or "CSV", as the content said
    sentences: int = 0      # AIS sentences with a good checksum (NMEA), or rows (CSV)
    skipped: int = 0        # lines that are not AIS: comments, other sentences ($GPGGA, $ARVSI, ...)
    failed: int = 0         # AIS sentences (or their tag blocks) failing their checksum, or malformed

    @staticmethod
    def summary(parts: list["AisRead"]) -> str:
        """'5,580 AIS sentences used, 3 other lines skipped, 0 failed their checksum' over the files."""
        used, skipped, failed = (sum(getattr(p, k) for p in parts) for k in ("sentences", "skipped", "failed"))
        kind = "rows" if all(p.kind == "CSV" for p in parts) else "AIS sentences"
        return f"{used:,} {kind} used, {skipped:,} other lines skipped, {failed:,} failed their checksum"


def _parse_time(text: str) -> float:
    value = datetime.fromisoformat(text.strip())
    if value.tzinfo is None:
        value = value.replace(tzinfo=timezone.utc)   # the archive writes UTC without an offset
    return value.timestamp()


def _file_bytes(path: Path, where: str) -> bytes:
    """The file's bytes, unpacked where it is gzip or a zip of one file (as archives ship AIS), whatever its
    name says."""
    try:
        data = path.read_bytes()
        if data[:2] == b"\x1f\x8b":
            return gzip.decompress(data)
        if data[:4] == b"PK\x03\x04":
            with zipfile.ZipFile(io.BytesIO(data)) as archive:
                members = [m for m in archive.infolist() if not m.is_dir()]
                if len(members) != 1:
                    raise _fail(where, f"{path.name} is a zip of {len(members)} files; give one AIS file (unzip "
                                       "it, and name each file in map.traffic.ais)")
                return archive.read(members[0])
    except (OSError, EOFError, zlib.error, zipfile.BadZipFile, gzip.BadGzipFile) as exc:
        raise _fail(where, f"cannot read {path.name} ({_one_line(exc)})") from None
    return data


def _one_line(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _csv_columns(header: list[str]) -> dict[str, str] | None:
    """The header's MMSI, time, LAT and LON columns (either spelling of CSV_COLUMNS, any case), or None."""
    lower = {name.strip().lower(): name for name in header}
    found = {}
    for key, spellings in CSV_COLUMNS.items():
        names = [lower[s.lower()] for s in spellings if s.lower() in lower]
        if not names:
            return None
        found[key] = names[0]
    return found


def _is_csv_header(line: bytes) -> bool:
    """A first line with an MMSI column: a CSV of the archive (an NMEA sentence has no such field)."""
    return any(field.strip().strip(b'"').lower() == b"mmsi" for field in line.split(b","))


def read_ais_csv(data: bytes, name: str, where: str) -> AisRead:
    """Positions from a CSV in the US AIS archive's columns (either spelling, see CSV_COLUMNS)."""
    try:
        reader = csv.DictReader(io.StringIO(data.decode("utf-8-sig")))
        header = reader.fieldnames or []
        columns = _csv_columns(header)
        if columns is None:
            raise _fail(where, f"{name} has no {missing_column(header)} column (its header: "
                               f"{', '.join(header[:8]) or 'none'}); AIS CSV needs the US archive's "
                               "columns MMSI, BaseDateTime, LAT, LON")
        rows = ([], [], [], [])
        count = 0
        for line, row in enumerate(reader, start=2):
            count += 1
            try:
                mmsi = int(row[columns["mmsi"]])
                t = _parse_time(row[columns["time"]])
                lat, lon = float(row[columns["lat"]]), float(row[columns["lon"]])
            except (TypeError, ValueError):
                raise _fail(where, f"{name} line {line}: cannot read MMSI, time, LAT, LON from "
                                   f"{[row.get(columns[k]) for k in ('mmsi', 'time', 'lat', 'lon')]}; "
                                   "fix or remove the line (times ISO 8601, e.g. 2024-03-01T00:00:00)") from None
            if abs(lat) > 90 or abs(lon) > 180:
                continue   # 91 / 181: "not available" in AIS
            for column, value in zip(rows, (mmsi, t, lon, lat)):
                column.append(value)
    except (UnicodeDecodeError, csv.Error) as exc:
        raise _fail(where, f"cannot read {name} as CSV ({_one_line(exc)})") from None
    return AisRead(_positions(rows), "CSV", sentences=count)


def missing_column(header: list[str]) -> str:
    """The first of MMSI, BaseDateTime, LAT, LON the header lacks (in the archive's legacy spelling)."""
    lower = {name.strip().lower() for name in header}
    return next(s[0] for s in CSV_COLUMNS.values() if not any(x.lower() in lower for x in s))


def _positions(rows) -> Positions:
    return Positions(np.array(rows[0], np.int64), np.array(rows[1], float), np.array(rows[2], float),
                     np.array(rows[3], float))


# One AIS sentence within a line: what may come before it (a tag block) and after it (the USCG NAIS log's
# fields, its last the UNIX time) is read apart.
AIS_SENTENCE = re.compile(rb"[!$][A-Z]{2}VD[MO],[^*\\]*\*[0-9A-Fa-f]{2}")
NAIS_TIME = re.compile(rb",(\d{9,10}(?:\.\d*)?)\s*$")
# A tag-block time before 2000-01-01 is no UNIX time of an AIS log (AIS came into use from 2002): a
# receiver's clock since it started (c:0002780328), which says nothing of the date without its epoch.
EARLIEST_UNIX_TIME = 946684800.0
# NMEA 4.10 gives c: in seconds; some receivers write milliseconds (13 digits)
MILLISECONDS_FROM = 1e11


def _tag_block_time(block, number: int, name: str, where: str, epoch: float | None) -> float | None:
    stamp = block.receiver_timestamp
    if stamp is None:
        return None
    try:
        t = float(stamp)
    except ValueError:
        return None
    if t >= MILLISECONDS_FROM:
        t /= 1000.0
    if t < EARLIEST_UNIX_TIME:
        if epoch is None:
            raise _fail(where, f"{name} line {number}: the tag-block time c:{stamp} is {_iso(t)}, a receiver's "
                               "uptime rather than a UNIX time; give map.traffic.tag_block_epoch = the UTC time "
                               "the receiver's clock started (ISO 8601), or a log with UNIX times")
        t += epoch
    return t


def read_ais_nmea(data: bytes, name: str, where: str, epoch: float | None = None) -> AisRead:
    """Positions from NMEA 0183 AIVDM/AIVDO sentences as receivers log them, decoded with pyais.

    Each sentence's time comes from its NMEA 4.10 tag block's `c:` (UNIX seconds; relative to `epoch` where
    the receiver counts from its start), else from the USCG NAIS log's last field (UNIX seconds), else from
    the Gatehouse `$PGHP` wrapper before it. Lines that are not AIS (comments, other talkers and sentences)
    are skipped and counted; AIS sentences that fail their checksum are skipped and counted. A sentence with
    no time is an error: its place in the window is unknown."""
    reader = _NmeaReader(name, where, epoch)
    for number, raw in enumerate(data.splitlines(), start=1):
        reader.read_line(number, raw)
    if reader.sentences == 0:
        raise _fail(where, f"{name} holds no valid NMEA AIS sentence (!AIVDM with a good checksum; "
                           f"{reader.skipped:,} other lines, {reader.failed:,} failed); give an NMEA log, or a CSV "
                           "in the US AIS archive's columns")
    return AisRead(_positions(reader.rows), "NMEA", sentences=reader.sentences, skipped=reader.skipped,
                   failed=reader.failed)


class _NmeaReader:
    """One NMEA log read line by line: the positions so far, the lines counted, the fragments of multi-part
    messages waiting for the rest, and the time a Gatehouse wrapper gave the sentence after it."""

    def __init__(self, name: str, where: str, epoch: float | None):
        self.name, self.where, self.epoch = name, where, epoch
        self.rows = ([], [], [], [])
        self.sentences = self.skipped = self.failed = 0
        self.pending: dict[tuple, list] = {}
        self.wrapper_time = None

    def read_line(self, number: int, raw: bytes) -> None:
        raw = raw.strip()
        if not raw:
            return
        found = AIS_SENTENCE.search(raw)
        if found is None:
            self._other_line(raw)
            return
        sentence = self._sentence(raw[:found.start()], found.group())
        if sentence is None:
            return
        valid, t = self._tag_time(sentence, number)
        if not valid or not sentence.is_valid:
            self.failed += 1
            return
        self.sentences += 1
        t = self._sentence_time(sentence, t, raw[found.end():], number)
        message, t = self._assembled(sentence, t)
        if message is not None:
            self._add(message, t)

    def _other_line(self, raw: bytes) -> None:
        """A line with no AIS sentence: a Gatehouse wrapper (its time kept for the next sentence), or a line
        skipped (a comment, another talker's sentence, a receiver's status line)."""
        from pyais.exceptions import AISBaseException
        from pyais.messages import GatehouseSentence, NMEASentenceFactory

        if raw[:5].upper() != b"$PGHP":
            self.skipped += 1
            return
        try:
            wrapper = NMEASentenceFactory.produce(raw)
        except (AISBaseException, ValueError, IndexError):
            wrapper = None
        if isinstance(wrapper, GatehouseSentence) and wrapper.is_valid:
            self.wrapper_time = wrapper.timestamp.replace(tzinfo=timezone.utc).timestamp()
        else:
            self.failed += 1

    def _sentence(self, prefix: bytes, text: bytes):
        """The AIS sentence with its tag block (the prefix, where it is one); None, counted, where it is none."""
        from pyais.exceptions import AISBaseException
        from pyais.messages import AISSentence, NMEASentenceFactory

        block = prefix if prefix[:1] == b"\\" and prefix[-1:] == b"\\" else b""
        try:
            sentence = NMEASentenceFactory.produce(block + text)
        except (AISBaseException, ValueError, IndexError):
            self.failed += 1
            return None
        if not isinstance(sentence, AISSentence):
            self.skipped += 1
            return None
        return sentence

    def _tag_time(self, sentence, number: int) -> tuple[bool, float | None]:
        """(whether its tag block, if any, is valid; the time it gives, or None)."""
        if sentence.tag_block is None:
            return True, None
        try:
            sentence.tag_block.init()
        except (ValueError, IndexError):
            return False, None
        if not sentence.tag_block.is_valid:
            return False, None
        return True, _tag_block_time(sentence.tag_block, number, self.name, self.where, self.epoch)

    def _sentence_time(self, sentence, t: float | None, trailer: bytes, number: int) -> float | None:
        """The tag block's time, else the NAIS log's after the sentence, else the wrapper's before it; an
        error where a message's first sentence has none."""
        if t is None and (nais := NAIS_TIME.search(trailer)):
            t = float(nais.group(1))
        if t is None and self.wrapper_time is not None:
            t = self.wrapper_time
        self.wrapper_time = None   # a wrapper times the one sentence after it
        if t is None and sentence.frag_num == 1:
            raise _fail(self.where, f"{self.name} line {number} has no time: NMEA AIS needs a tag block with the "
                                    "UNIX time in seconds before each sentence (\\c:1709251200*hh\\!AIVDM,...), the "
                                    "NAIS log's UNIX time after it, or a $PGHP wrapper")
        return t

    def _assembled(self, sentence, t: float | None):
        """(the message once all its fragments are in, else None; its first fragment's time)."""
        from pyais.messages import NMEAMessage

        if sentence.frag_cnt <= 1:
            return sentence, t
        key = (sentence.seq_id, sentence.channel)
        parts = self.pending.setdefault(key, [])
        if sentence.frag_num == 1:
            parts.clear()
            parts.append(t)
        elif not parts:
            return None, t   # its first fragment was lost
        parts.append(sentence)
        if len(parts) - 1 < sentence.frag_cnt:
            return None, t
        del self.pending[key]
        return NMEAMessage.assemble_from_iterable(parts[1:]), parts[0]

    def _add(self, message, t: float | None) -> None:
        try:
            decoded = message.decode()
        except Exception:   # noqa: BLE001 - pyais raises several types for a payload it cannot decode
            return
        if decoded.msg_type not in POSITION_TYPES:
            return
        lat, lon = decoded.lat, decoded.lon
        if lat is None or lon is None or abs(lat) > 90 or abs(lon) > 180:
            return   # 91 / 181: "not available"
        for column, value in zip(self.rows, (int(decoded.mmsi), t, float(lon), float(lat))):
            column.append(value)


def read_ais(path: Path, where: str, *, epoch: float | None = None, max_failed_share: float = 1.0) -> AisRead:
    """An AIS file, told apart by its content (not its name): the US archive's CSV (a header with MMSI), or
    NMEA sentences in any of the logs' layouts; refused where more than `max_failed_share` of its AIS
    sentences fail their checksum (a bad radio link or a damaged file: the density would be wrong)."""
    data = _file_bytes(path, where)
    first = next((line.strip() for line in data[:65536].splitlines()
                  if line.strip() and not line.strip().startswith(b"#")), b"")
    if _is_csv_header(first):
        return read_ais_csv(data, path.name, where)
    if not AIS_SENTENCE.search(data[:1 << 20]) and not first[:1] in (b"!", b"\\", b"$"):
        shown = first[:40].decode("ascii", "replace")
        raise _fail(where, f"{path.name} is neither NMEA AIS (!AIVDM sentences) nor AIS CSV (a header with MMSI, "
                           f"BaseDateTime, LAT, LON): its first line is {shown!r}; give an AIS log or the US "
                           "archive's CSV")
    read = read_ais_nmea(data, path.name, where, epoch)
    total = read.sentences + read.failed
    if read.failed > max_failed_share * total:
        raise _fail(where, f"{path.name}: {read.failed:,} of its {total:,} AIS sentences ({100 * read.failed / total:.1f} %) "
                           f"fail their checksum, more than map.traffic.max_failed_share = {max_failed_share:g}; "
                           "the density would be wrong: give a cleaner log, or raise max_failed_share")
    return read


def vessel_hours_density(positions: Positions, grid, start: float, end: float) -> tuple[np.ndarray, int]:
    """(vessels per km2 at any one time per cell, reports used): each report holds its vessel for the time
    until its next report, at most MAX_REPORT_GAP_S and not past `end`, in the report's cell."""
    inside = (positions.time >= start) & (positions.time < end)
    mmsi, t = positions.mmsi[inside], positions.time[inside]
    x, y = grid.lonlat_to_xy(positions.lon[inside], positions.lat[inside])
    rows, cols = grid.xy_to_cell(x, y)
    order = np.lexsort((t, mmsi))
    mmsi, t, rows, cols = mmsi[order], t[order], rows[order], cols[order]
    held = np.empty_like(t)
    if t.size:
        nxt = np.append(t[1:], np.inf)
        same = np.append(mmsi[1:] == mmsi[:-1], False)
        held = np.minimum(np.where(same, nxt, np.inf), t + MAX_REPORT_GAP_S)
        held = np.minimum(held, end) - t
    on_grid = grid.in_bounds(rows, cols)
    seconds = np.zeros(grid.shape)
    np.add.at(seconds, (rows[on_grid], cols[on_grid]), held[on_grid])
    cell_km2 = (grid.cell_size / 1000.0) ** 2
    return seconds / (end - start) / cell_km2, int(on_grid.sum())


def read_density_raster(path: Path, grid, where: str, scale: float) -> np.ndarray:
    """The raster's band 1 averaged onto the grid (any CRS), times `scale`; it must cover every cell."""
    import rasterio
    from rasterio.errors import RasterioError
    from rasterio.warp import Resampling, reproject

    name = path.name
    try:
        with rasterio.open(path) as src:
            if src.crs is None:
                raise _fail(where, f"{name} has no CRS; write one into it (e.g. gdal_edit.py -a_srs EPSG:4326)")
            out = np.full(grid.shape, np.nan)
            reproject(source=rasterio.band(src, 1), destination=out, src_nodata=src.nodata,
                      dst_transform=grid.transform, dst_crs=rasterio.crs.CRS.from_wkt(grid.crs.to_wkt()),
                      dst_nodata=np.nan, resampling=Resampling.average)
    except RasterioError as exc:
        raise _fail(where, f"cannot read {name} as a raster ({_one_line(exc)})") from None
    missing = ~np.isfinite(out)
    if missing.any():
        lon0, lat0 = grid.cell_to_lonlat(grid.height - 1, 0)
        lon1, lat1 = grid.cell_to_lonlat(0, grid.width - 1)
        raise _fail(where, f"{name} does not cover the mission: {int(missing.sum())} of {missing.size} grid cells "
                           f"have no traffic value (the grid spans lon {lon0:.4f}..{lon1:.4f}, lat {lat0:.4f}.."
                           f"{lat1:.4f}); give a raster over the whole map, with 0 where there is no traffic")
    if (out < 0).any():
        raise _fail(where, f"{name} has negative densities (least {out.min():g}); a density is >= 0 vessels per km2")
    return out * scale


def surfacing_risk(density_km2: np.ndarray, exposure_s: float, encounter_m: float, speed_m_s: float) -> np.ndarray:
    """P(one surfacing fails) per cell: p = 1 - exp(-D * 2 r v * T), D in vessels per m2 (module docstring)."""
    rate = np.asarray(density_km2, float) / 1e6 * 2.0 * encounter_m * speed_m_s
    return -np.expm1(-rate * exposure_s)


def traffic_layer(ref, grid, exposure_s: float) -> TrafficLayer:
    """The mission's `[map.traffic]` on `grid`: density and surfacing risk per cell."""
    if ref.raster is not None:
        density = read_density_raster(ref.raster, grid, ref.where("raster"), ref.scale)
        source = f"raster {ref.raster.name}"
    else:
        epoch = ref.tag_block_epoch.timestamp() if ref.tag_block_epoch is not None else None
        parts = [read_ais(path, ref.where(f"ais[{i}]"), epoch=epoch, max_failed_share=ref.max_failed_share)
                 for i, path in enumerate(ref.ais)]
        positions = Positions.concat([part.positions for part in parts])
        start, end = ref.start.timestamp(), ref.end.timestamp()
        density, used = vessel_hours_density(positions, grid, start, end)
        if used == 0:
            first, last = (positions.time.min(), positions.time.max()) if positions.time.size else (math.nan,) * 2
            seen = (f"its {positions.time.size} positions lie between {_iso(first)} and {_iso(last)}"
                    if positions.time.size else "it holds no position report")
            raise _fail(ref.where("ais"), f"no AIS position on the map in the window {_iso(start)} .. {_iso(end)} "
                                          f"({seen}, or off the map); set map.traffic.start and end to "
                                          "the data's time span, or give AIS data of this area")
        source = (f"AIS {', '.join(p.name for p in ref.ais)} ({AisRead.summary(parts)}), {used} reports on the "
                  f"map in {_iso(start)} .. {_iso(end)}")
    risk = surfacing_risk(density, exposure_s, ref.encounter_m, ref.vessel_speed_m_s)
    return TrafficLayer(density=density, risk=risk, source=source)


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
