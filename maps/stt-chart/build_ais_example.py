"""Write `ais_example.csv` and `ais_example.nmea`: AIS traffic MADE UP for the example, not real vessels.

One day (2024-03-01, UTC) of invented vessel tracks off south-west St. Thomas, in the two formats w2l-mission
reads (maps/stt-chart/AIS.md): the US AIS archive's CSV columns and NMEA 0183 !AIVDM sentences with an NMEA
4.10 tag block `\\c:UNIX_SECONDS*hh\\` (the time convention of docs/DESIGN.md, "Traffic: a graded surfacing risk"). Both
hold the same positions: each is quantized to AIS's 1/10,000 minute of arc and written with the 6 decimals pyais
decodes, so the two files give the same density to the last bit.

    python maps/stt-chart/build_ais_example.py     # rewrites both files, identically (seeded)

The MMSIs (100000001...) are in MID 100, which no country holds, and every name starts with EXAMPLE.
"""

from __future__ import annotations

import csv
import math
from datetime import datetime, timezone
from functools import reduce
from pathlib import Path

import numpy as np
from pyais import encode_dict

HERE = Path(__file__).resolve().parent
DAY = datetime(2024, 3, 1, tzinfo=timezone.utc).timestamp()
SEED = 20240301
M_PER_DEG_LAT = 111_320.0
CSV_HEADER = ["MMSI", "BaseDateTime", "LAT", "LON", "SOG", "COG", "Heading", "VesselName", "IMO", "CallSign",
              "VesselType", "Status", "Length", "Width", "Draft", "Cargo", "TransceiverClass"]
MS_PER_KNOT = 0.514444

# (name, transits a day, the lane's lon/lat points, speed m/s, spread across the lane m, AIS class, report s,
#  vessel type, hours UTC in which transits start)
# A lane ends off the map or at a landing (on land): a vessel's last report is held for up to 10 minutes
# (docs/DESIGN.md, "Traffic: a graded surfacing risk"), which in the water would make a busy spot of a lane's mere end.
LANES = [
    ("EXAMPLE SHIP", 10, [(-65.020, 18.3245), (-64.935, 18.3255)], 6.0, 60.0, "A", 10.0, 70, (0, 24)),
    ("EXAMPLE DIVE BOAT", 40, [(-65.020, 18.3365), (-64.9775, 18.3432)], 3.0, 40.0, "B", 30.0, 37, (11, 23)),
    ("EXAMPLE TENDER", 30, [(-64.9720, 18.2980), (-64.9705, 18.3270), (-64.9635, 18.3330)], 4.0, 30.0, "B", 30.0,
     31, (11, 23)),
]
# ships at anchor in the 33 CFR 110.250 anchorage (already a no-surface zone), reporting every 3 minutes
ANCHORED = [("EXAMPLE TANKER AT ANCHOR", (-64.9790, 18.3200)), ("EXAMPLE CARGO AT ANCHOR", (-64.9815, 18.3215))]


def quantize(deg: float) -> float:
    """A coordinate as AIS carries it (1/600,000 degree) and pyais decodes it (6 decimals)."""
    return round(round(deg * 600_000.0) / 600_000.0, 6)


def tag_block(unix: int) -> str:
    body = f"c:{unix},s:example"
    checksum = reduce(lambda a, ch: a ^ ord(ch), body, 0)
    return f"\\{body}*{checksum:02X}\\"


def transit(rng, start_t, points, speed, spread, every):
    """(t, lon, lat, sog kn, cog deg) reports along the lane's points, offset across it by one draw of
    `spread` (the same for every leg: a vessel keeps to its side of the lane)."""
    offset = rng.normal(0.0, spread)
    out = []
    t0 = start_t
    for a, b in zip(points[:-1], points[1:]):
        lat0 = math.radians((a[1] + b[1]) / 2)
        east = (b[0] - a[0]) * M_PER_DEG_LAT * math.cos(lat0)
        north = (b[1] - a[1]) * M_PER_DEG_LAT
        length = math.hypot(east, north)
        across = (-north / length * offset, east / length * offset)
        cog = math.degrees(math.atan2(east, north)) % 360.0
        for s in np.arange(0.0, length, speed * every):
            t = t0 + s / speed + rng.uniform(-0.5, 0.5)   # reports are not exactly periodic
            lon = a[0] + (east * s / length + across[0]) / (M_PER_DEG_LAT * math.cos(lat0))
            lat = a[1] + (north * s / length + across[1]) / M_PER_DEG_LAT
            out.append((int(round(t)), quantize(lon), quantize(lat), round(speed / MS_PER_KNOT, 1), round(cog, 1)))
        t0 += length / speed
    return out


def build():
    rng = np.random.default_rng(SEED)
    rows = []   # (t, mmsi, lon, lat, sog, cog, name, class, type, status)
    mmsi = 100_000_000
    for name, count, points, speed, spread, klass, every, vtype, (h0, h1) in LANES:
        for k in range(count):
            mmsi += 1
            start = DAY + rng.uniform(h0 * 3600.0, h1 * 3600.0 - 1800.0)
            way = points if k % 2 == 0 else points[::-1]   # in and out
            for t, lon, lat, sog, cog in transit(rng, start, way, speed, spread, every):
                rows.append((t, mmsi, lon, lat, sog, cog, f"{name} {k + 1}", klass, vtype, 0))
    for name, (lon, lat) in ANCHORED:
        mmsi += 1
        for t in np.arange(DAY, DAY + 86_400.0, 180.0):
            rows.append((int(t), mmsi, quantize(lon + rng.normal(0, 2e-5)), quantize(lat + rng.normal(0, 2e-5)),
                         0.1, 0.0, name, "A", 80, 1))
    rows.sort()
    return rows


def write(rows) -> None:
    with open(HERE / "ais_example.csv", "w", newline="") as handle:
        out = csv.writer(handle, lineterminator="\n")
        out.writerow(CSV_HEADER)
        for t, mmsi, lon, lat, sog, cog, name, klass, vtype, status in rows:
            when = datetime.fromtimestamp(t, timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")
            out.writerow([mmsi, when, f"{lat:.6f}", f"{lon:.6f}", f"{sog:.1f}", f"{cog:.1f}", "511", name, "", "",
                          vtype, status if klass == "A" else "", "", "", "", "", klass])
    with open(HERE / "ais_example.nmea", "w", newline="\n") as handle:
        for t, mmsi, lon, lat, sog, cog, name, klass, vtype, status in rows:
            message = {"msg_type": 1 if klass == "A" else 18, "mmsi": mmsi, "lon": lon, "lat": lat, "speed": sog,
                       "course": cog, "heading": 511}
            if klass == "A":
                message["status"] = status
            for sentence in encode_dict(message, talker_id="AIVDM"):
                handle.write(f"{tag_block(t)}{sentence}\n")


if __name__ == "__main__":
    rows = build()
    write(rows)
    print(f"wrote {len(rows)} made-up position reports of {len({r[1] for r in rows})} vessels to "
          f"{HERE / 'ais_example.csv'} and {HERE / 'ais_example.nmea'}")
