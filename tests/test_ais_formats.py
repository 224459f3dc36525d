"""AIS as it is logged (issue 21, docs/DESIGN.md, "Traffic: a graded surfacing risk"): NMEA with tag blocks, the USCG
NAIS log, Gatehouse wrappers, `.nm4`, the archive's CSV in both spellings, gzip and zip, told apart by content; non-AIS
lines skipped and counted, checksum failures counted and a file with too many refused, relative tag-block times
refused without their epoch. Each format is written from the example's NMEA and must give exactly the
density of the same positions in CSV."""

import gzip
import io
import zipfile
from datetime import datetime, timezone
from functools import reduce
from pathlib import Path

import numpy as np
import pytest

from test_traffic import DAY, EXAMPLE, utm_grid, write_mission
from w2l_mission.cli import main
from w2l_mission.errors import W2LError
from w2l_mission.geo.traffic import read_ais, vessel_hours_density
from w2l_mission.scenario import load_scenario

DATA = Path(__file__).resolve().parent / "data" / "ais"
EPOCH = DAY - 30 * 86400.0    # a receiver switched on a month before the window


def example_lines() -> list[tuple[int, str]]:
    """(UNIX time, the bare sentence) of each line of the example's NMEA file."""
    out = []
    for line in (EXAMPLE / "ais_example.nmea").read_text().splitlines():
        block, sentence = line[1:].split("\\", 1)
        out.append((int(block.split(",")[0].removeprefix("c:")), sentence))
    return out


def nmea_checksum(body: str) -> str:
    return f"{reduce(lambda a, b: a ^ b, body.encode(), 0):02X}"


def tagged(c: int | str, sentence: str) -> str:
    body = f"c:{c},s:test"
    return f"\\{body}*{nmea_checksum(body)}\\{sentence}"


def nais(t: int, sentence: str) -> str:
    """The USCG NAIS log: the sentence, the receiver's fields, its UNIX time last."""
    return f"{sentence},s28087,d-109,T57.32149948,x63,S1719,r003669946,{t}"


def gatehouse(t: int, sentence: str) -> list[str]:
    moment = datetime.fromtimestamp(t, timezone.utc)
    body = (f"PGHP,1,{moment.year},{moment.month},{moment.day},{moment.hour},{moment.minute},{moment.second},0,"
            f"338,2,,1,{sentence[-2:]}")
    return [f"${body}*{nmea_checksum(body)}", sentence]


def with_noise(lines: list[str], every: int = 97) -> list[str]:
    """A receiver's log: comments, other talkers' sentences and a few AIS sentences with a bad checksum."""
    out = ["# receiver log, made for the tests", ""]
    for i, line in enumerate(lines):
        if i % every == 0:
            out += ["$GPGGA,000000.00,1820.000,N,06458.000,W,1,08,0.9,10.0,M,,M,,*47",
                    "$ARVSI,r003669946,,000000.00,1,-109,0*1F", "// status: ok"]
        if i % (every * 13) == 5:
            out.append(line[:-2] + ("00" if line[-2:] != "00" else "01"))   # a corrupted sentence
        out.append(line)
    return out


def write(path: Path, lines: list[str], *, pack: str = "") -> Path:
    data = ("\n".join(lines) + "\n").encode()
    if pack == "gzip":
        data = gzip.compress(data, mtime=0)
    elif pack == "zip":
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w") as archive:
            archive.writestr("log.nm4", data)
        data = buffer.getvalue()
    path.write_bytes(data)
    return path


def snake_case_csv(path: Path) -> Path:
    """The archive's 2024 export: the same rows with its snake_case header."""
    lines = (EXAMPLE / "ais_example.csv").read_text().splitlines()
    header = ("mmsi,base_date_time,latitude,longitude,sog,cog,heading,vessel_name,imo,call_sign,vessel_type,"
              "status,length,width,draft,cargo,transceiver")
    path.write_text("\n".join([header] + lines[1:]) + "\n")
    return path


FORMATS = {
    "nm4 with tag blocks": lambda d, s: write(d / "log.nm4", [tagged(t, x) for t, x in s]),
    "NAIS log": lambda d, s: write(d / "nais.txt", [nais(t, x) for t, x in s]),
    "Gatehouse wrappers": lambda d, s: write(d / "gh.log", [y for t, x in s for y in gatehouse(t, x)]),
    "comments, other talkers, bad checksums": lambda d, s: write(d / "noisy.nmea",
                                                                  with_noise([tagged(t, x) for t, x in s])),
    "relative tag-block times with their epoch": lambda d, s: write(
        d / "uptime.ais", [tagged(f"{t - int(EPOCH):010d}", x) for t, x in s]),
    "gzip, any name": lambda d, s: write(d / "log.dat", [tagged(t, x) for t, x in s], pack="gzip"),
    "zip of one log": lambda d, s: write(d / "log.zip", [nais(t, x) for t, x in s], pack="zip"),
    "CSV, snake_case header, no .csv name": lambda d, s: snake_case_csv(d / "export.txt"),
}


@pytest.fixture(scope="module")
def csv_density():
    grid = utm_grid((120, 140))
    read = read_ais(EXAMPLE / "ais_example.csv", "csv")
    return grid, vessel_hours_density(read.positions, grid, DAY, DAY + 86400)


@pytest.mark.parametrize("kind", FORMATS)
def test_each_format_gives_the_density_of_the_same_positions_in_csv(tmp_path, csv_density, kind):
    grid, (expected, used) = csv_density
    path = FORMATS[kind](tmp_path, example_lines())
    read = read_ais(path, "ais", epoch=EPOCH if "epoch" in kind else None)
    density, used_here = vessel_hours_density(read.positions, grid, DAY, DAY + 86400)
    assert used_here == used > 1000
    np.testing.assert_array_equal(density, expected)
    if kind.startswith("comments"):
        assert read.skipped == 3 * len(range(0, len(example_lines()), 97)) + 1   # and the comment on top
        assert read.failed == len(range(5, len(example_lines()), 97 * 13)) > 0
        assert read.sentences == len(example_lines())


def test_the_counts_are_reported_in_the_grid_summary(tmp_path, capsys):
    log = FORMATS["comments, other talkers, bad checksums"](tmp_path, example_lines())
    mission = write_mission(tmp_path, f'ais = ["{log}"]\nstart = "2024-03-01T00:00:00Z"\nend = "2024-03-02T00:00:00Z"')
    assert main(["grid", str(mission), "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    read = read_ais(log, "ais")
    assert (f"{read.sentences:,} AIS sentences used, {read.skipped:,} other lines skipped, {read.failed:,} failed "
            "their checksum") in out
    # the share of the water with traffic is counted over the same water cells as the largest risk
    scenario = load_scenario(mission)
    busy, water = scenario.traffic.cells_with_traffic(scenario.grid.classes)
    assert 0 < busy < water and f"on the {water:,} water cells ({busy:,} of them with traffic" in out


def test_the_real_pyais_logs_skip_comments_and_time_by_the_gatehouse_wrapper(tmp_path):
    # pyais' messages.ais: comments are skipped, and the first sentence (line 3, after them) has no time
    with pytest.raises(W2LError, match="pyais_messages.ais line 3 has no time"):
        read_ais(DATA / "pyais_messages.ais", "ais")
    # pyais' timestamped.ais: the $PGHP wrapper times the sentence after it; line 6 has none
    with pytest.raises(W2LError, match="pyais_timestamped.ais line 6 has no time"):
        read_ais(DATA / "pyais_timestamped.ais", "ais")
    head = tmp_path / "head.ais"
    head.write_bytes(b"\n".join((DATA / "pyais_timestamped.ais").read_bytes().splitlines()[:2]))
    read = read_ais(head, "ais")
    assert read.sentences == 1 and read.failed == 0
    # its milliseconds field is 10
    assert read.positions.time.tolist() == [datetime(2008, 5, 9, 0, 0, 0, 10_000, tzinfo=timezone.utc).timestamp()]
    from pyais import decode

    assert read.positions.mmsi.tolist() == [decode(b"!AIVDM,1,1,,B,15NBj>PP1gG>1PVKTDTUJOv00<0M,0*09").mmsi]


BAD = [
    ("relative", lambda d, s: write(d / "uptime.nm4", [tagged(f"{t - int(EPOCH):010d}", x) for t, x in s]), "",
     ["uptime.nm4 line 1", "c:0002592000", "receiver's uptime", "map.traffic.tag_block_epoch"]),
    ("half fail", lambda d, s: write(d / "bad.nmea", [tagged(t, x if i % 2 else x[:-2] + "00")
                                                      for i, (t, x) in enumerate(s)]), "",
     ["bad.nmea", "fail their checksum", "max_failed_share = 0.05"]),
    ("half fail, share raised to 0.6", lambda d, s: write(d / "bad.nmea", [tagged(t, x if i % 2 else x[:-2] + "00")
                                                                          for i, (t, x) in enumerate(s)]),
     "max_failed_share = 0.6", ["max_failed_share = 0.6"]),
    ("not AIS", lambda d, s: write(d / "notes.txt", ["this is not AIS", "nor is this"]), "",
     ["notes.txt is neither NMEA AIS", "'this is not AIS'"]),
    ("zip of two", lambda d, s: _zip_of_two(d / "two.zip"), "", ["two.zip is a zip of 2 files"]),
    ("bad epoch", lambda d, s: write(d / "x.nm4", [tagged(t, x) for t, x in s[:5]]), 'tag_block_epoch = "soon"',
     ["map.traffic.tag_block_epoch", "not an ISO 8601 time"]),
    ("share out of range", lambda d, s: write(d / "x.nm4", [tagged(t, x) for t, x in s[:5]]),
     "max_failed_share = 5", ["map.traffic.max_failed_share", "[0, 1]"]),
]


def _zip_of_two(path: Path) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("a.nm4", "x")
        archive.writestr("b.nm4", "y")
    return path


@pytest.mark.parametrize("name, make, extra, fragments", BAD, ids=[b[0] for b in BAD])
def test_bad_ais_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, name, make, extra, fragments):
    path = make(tmp_path, example_lines())
    mission = write_mission(tmp_path, f'ais = ["{path}"]\nstart = "2024-03-01T00:00:00Z"\n'
                                      f'end = "2024-03-02T00:00:00Z"\n{extra}')
    out = tmp_path / "out"
    code = main(["grid", str(mission), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    if name.endswith("0.6"):
        assert code == 0, err   # the user's share lets the file through
        return
    assert code == 2 and "\n" not in err and "Traceback" not in err, err
    assert not out.exists()
    for fragment in fragments:
        assert fragment in err, err
