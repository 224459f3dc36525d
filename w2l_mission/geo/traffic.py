"""Vessel traffic as a graded surfacing risk (docs/DESIGN.md §2.5).

A surfaced AUV is a small, low object that ships do not see on radar; the risk of a surfacing grows with the
traffic where it happens. `[map.traffic]` gives the density of vessels per cell in one of two ways:

- a **density raster** (`raster`, any CRS, reprojected onto the grid with rasterio, averaged): vessels per
  km2 at any one time, after multiplying by `scale` (e.g. 1 / 730 for EMODnet's hours per km2 per month);
- **AIS positions** (`ais`): the US archive's CSV (MarineCadastre / AccessAIS: MMSI, BaseDateTime, LAT, LON,
  ...; also its snake_case export mmsi, base_date_time, longitude, latitude) or NMEA AIVDM/AIVDO sentences
  decoded with pyais (position reports, message types 1, 2, 3, 18, 19, 27). Counted as **vessel-hours**
  over the window [start, end): each report stands for the time until the same vessel's next report, at
  most `MAX_REPORT_GAP_S` (a longer gap is a vessel out of range, not one sitting still), in the cell of the
  report; divided by the window's hours and the cell's area, vessels per km2 at any one time. Time, not
  report counts: a class A vessel reports every 2-10 s under way, a class B every 30 s, the archive once a
  minute, and a cell should not look busier because its vessels talk more.

NMEA carries no date, so each sentence's time is read from its NMEA 4.10 tag block, `\\c:UNIX_SECONDS*hh\\`
before the `!AIVDM` (as shore stations, gpsd and AIS-catcher write logs); a line without one is an error,
since its place in the window is unknown.

The density D (vessels per m2) becomes the probability that one surfacing fails by collision with a Poisson
encounter model: a vessel within `encounter_m` (r) of the vehicle during the T seconds it is at or near the
surface (`gps_fix_hold_s + surface_time_s`) counts as a collision; vessels move at `vessel_speed_m_s` (v), so
they sweep 2 r v m2 per second past it and

    p = 1 - exp(-D * 2 r v * T).

No-surface zones stay and mean p = 1 (their own cause); `surfacing_risk` is the traffic's p per cell.
"""

from __future__ import annotations

import csv
import math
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
NMEA_SUFFIXES = (".nmea", ".txt", ".log", ".ais")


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


def _fail(where: str, message: str) -> W2LError:
    return input_error(None, where, message)


def _parse_time(text: str) -> float:
    value = datetime.fromisoformat(text.strip())
    if value.tzinfo is None:
        value = value.replace(tzinfo=timezone.utc)   # the archive writes UTC without an offset
    return value.timestamp()


def read_ais_csv(path: Path, where: str) -> Positions:
    """Positions from a CSV in the US AIS archive's columns (either spelling, see CSV_COLUMNS)."""
    name = path.name
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            reader = csv.DictReader(handle)
            header = reader.fieldnames or []
            columns = {}
            for key, spellings in CSV_COLUMNS.items():
                found = [c for c in spellings if c in header]
                if not found:
                    raise _fail(where, f"{name} has no {spellings[0]} column (its header: "
                                       f"{', '.join(header[:8]) or 'none'}); AIS CSV needs the US archive's "
                                       "columns MMSI, BaseDateTime, LAT, LON")
                columns[key] = found[0]
            rows = ([], [], [], [])
            for line, row in enumerate(reader, start=2):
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
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _fail(where, f"cannot read {name} as CSV ({exc})") from None
    return Positions(np.array(rows[0], np.int64), np.array(rows[1], float), np.array(rows[2], float),
                     np.array(rows[3], float))


def read_ais_nmea(path: Path, where: str) -> Positions:
    """Positions from NMEA 0183 AIVDM/AIVDO sentences, each timed by its tag block's `c:` (UNIX seconds).

    Multi-sentence messages are assembled; sentences that fail their checksum are skipped (a receiver log
    has a few), but a file in which no line is an AIS sentence, or a sentence without a time, is an error."""
    from pyais.exceptions import InvalidNMEAMessageException, NonPrintableCharacterException, UnknownMessageException
    from pyais.messages import AISSentence, NMEAMessage, NMEASentenceFactory

    name = path.name
    rows = ([], [], [], [])
    sentences = 0
    pending: dict[tuple, list] = {}
    try:
        lines = path.read_bytes().splitlines()
    except OSError as exc:
        raise _fail(where, f"cannot read {name} ({exc})") from None
    for number, raw in enumerate(lines, start=1):
        raw = raw.strip()
        if not raw:
            continue
        try:
            sentence = NMEASentenceFactory.produce(raw)
        except (InvalidNMEAMessageException, NonPrintableCharacterException, UnknownMessageException, ValueError):
            raise _fail(where, f"{name} line {number} is not an NMEA AIS sentence ({raw[:40].decode('ascii', 'replace')!r}); "
                               "give one !AIVDM sentence per line, each after a tag block \\c:UNIX_SECONDS*hh\\") from None
        if not isinstance(sentence, AISSentence) or not sentence.is_valid:
            continue
        sentences += 1
        block = sentence.tag_block
        stamp = None
        if block is not None:
            block.init()
            stamp = block.receiver_timestamp
        try:
            t = float(stamp) if stamp is not None else None
        except ValueError:
            t = None
        if t is None and sentence.frag_num == 1:
            raise _fail(where, f"{name} line {number} has no time: NMEA AIS needs a tag block with the UNIX time "
                               "in seconds before each sentence, e.g. \\c:1709251200*hh\\!AIVDM,...")
        if sentence.frag_cnt > 1:
            key = (sentence.seq_id, sentence.channel)
            parts = pending.setdefault(key, [])
            if sentence.frag_num == 1:
                parts.clear()
                parts.append(t)
            parts.append(sentence)
            if len(parts) - 1 < sentence.frag_cnt:
                continue
            t, message = parts[0], NMEAMessage.assemble_from_iterable(parts[1:])
            del pending[key]
        else:
            message = sentence
        try:
            decoded = message.decode()
        except Exception:   # noqa: BLE001 - pyais raises several types for a payload it cannot decode
            continue
        if decoded.msg_type not in POSITION_TYPES:
            continue
        lat, lon = decoded.lat, decoded.lon
        if lat is None or lon is None or abs(lat) > 90 or abs(lon) > 180:
            continue   # 91 / 181: "not available"
        for column, value in zip(rows, (int(decoded.mmsi), t, float(lon), float(lat))):
            column.append(value)
    if sentences == 0:
        raise _fail(where, f"{name} holds no valid NMEA AIS sentence (!AIVDM with a good checksum); give an "
                           "NMEA log, or a .csv in the US AIS archive's columns")
    return Positions(np.array(rows[0], np.int64), np.array(rows[1], float), np.array(rows[2], float),
                     np.array(rows[3], float))


def read_ais(path: Path, where: str) -> Positions:
    """A `.csv` is the US archive's table; `.nmea`, `.txt`, `.log`, `.ais` are NMEA sentences."""
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_ais_csv(path, where)
    if suffix in NMEA_SUFFIXES:
        return read_ais_nmea(path, where)
    raise _fail(where, f"{path.name}: unknown AIS file type {suffix or '(none)'}; name CSV files .csv and NMEA "
                       f"logs {', '.join(NMEA_SUFFIXES)}")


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
        raise _fail(where, f"cannot read {name} as a raster ({exc})") from None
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
        parts = [read_ais(path, ref.where(f"ais[{i}]")) for i, path in enumerate(ref.ais)]
        positions = Positions.concat(parts)
        start, end = ref.start.timestamp(), ref.end.timestamp()
        density, used = vessel_hours_density(positions, grid, start, end)
        if used == 0:
            first, last = (positions.time.min(), positions.time.max()) if positions.time.size else (math.nan,) * 2
            seen = (f"its {positions.time.size} positions lie between {_iso(first)} and {_iso(last)}"
                    if positions.time.size else "it holds no position report")
            raise _fail(ref.where("ais"), f"no AIS position on the map in the window {_iso(start)} .. {_iso(end)} "
                                          f"({seen}, or off the map); set map.traffic.start and end to "
                                          "the data's time span, or give AIS data of this area")
        source = f"AIS {', '.join(p.name for p in ref.ais)}, {used} reports, {_iso(start)} .. {_iso(end)}"
    risk = surfacing_risk(density, exposure_s, ref.encounter_m, ref.vessel_speed_m_s)
    return TrafficLayer(density=density, risk=risk, source=source)


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
