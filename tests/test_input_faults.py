"""Bad input a new, careless or hostile user gives (issue 22): each is one line naming the file, the field and
the fix, exit 2, no traceback, no hang, nothing of the user's lost. Signals are in test_signals.py, --dask
in test_dask_faults.py."""

import io
import os
import shutil
import signal
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from w2l_mission.cli import main
from w2l_mission.config import load_mission
from w2l_mission.errors import W2LError
from w2l_mission.resources import check_fits_memory
from w2l_mission.scenario import BUILTIN_MISSIONS, data_root, resolve_mission

REPO = Path(__file__).resolve().parent.parent
STT_LAND = REPO / "maps" / "stt" / "gshhg_f_land_stt.geojson"
SMALL = ["--runs", "200", "--simulations", "200", "--particles", "100", "--quiet"]


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def small_mission(folder: Path, *, top: str = "", map_lines: str | None = None, tail: str = "",
                  name: str = "small") -> Path:
    """A mission on the bundled St. Thomas coastline, written into `folder`."""
    land = f'land = ["{STT_LAND}"]' if map_lines is None else map_lines
    path = folder / f"{name}.toml"
    path.write_text(f"""{top}
start = [-64.978, 18.343]
goal = [-64.963, 18.333]
bounds = [-65.005, 18.310, -64.950, 18.352]
cell_size_m = 50.0
snap_max_m = 250.0

[map]
{land}
{tail}
""")
    return path


# --- item 1: a deeply nested value ---------------------------------------------------------------------------


def test_a_value_nested_thousands_deep_is_one_line(tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    line = one_line(capsys)
    assert "deep.toml: values nested too deeply" in line


def test_a_value_nested_deep_enough_for_the_message_but_not_the_reader_is_one_line(tmp_path, capsys):
    # tomllib reads 600 levels; printing it back in "unknown key" does not fit Python's stack
    depth = 990
    path = tmp_path / "deep.toml"
    path.write_text('name = "x"\n[map]\nland = ' + "[" * depth + "]" * depth + "\n")
    code = main(["grid", str(path), "-o", str(tmp_path / "out")])
    line = one_line(capsys)
    assert code == 2 and "deep.toml" in line


# --- items 2 and 20: the budget ------------------------------------------------------------------------------


@pytest.mark.parametrize("where, value", [("[planner.cc-pomcp]", "inf"), ("[planner.cc-pomcp]", "0.0"),
                                          ("[planner]", "inf"), ("[planner]", "0"), ("[planner.cc-pomcp]", "-0.0")])
def test_a_budget_outside_0_1_is_refused_naming_the_table(tmp_path, where, value):
    path = small_mission(tmp_path, tail=f"\n{where}\nc_hat = {value}\n")
    with pytest.raises(W2LError) as caught:
        load_mission(path)
    message = str(caught.value)
    field = "planner.cc-pomcp.c_hat" if where == "[planner.cc-pomcp]" else "planner.c_hat"
    assert f"small.toml: {field}: CC-POMCP's failure budget must be in (0, 1]" in message
    assert "[planner.cc-pomcp]" in message and "[planners." not in message


def test_pomcp_keeps_its_infinite_budget(tmp_path):
    mission = load_mission(small_mission(tmp_path, tail="\n[planner.pomcp]\nc_hat = inf\n"))
    assert mission.planners["pomcp"].search.c_hat == float("inf")


@pytest.mark.parametrize("planner", ["cc-pomcp", "optimal"])
def test_a_zero_or_infinite_budget_is_refused_before_any_search(tmp_path, capsys, monkeypatch, planner):
    import w2l_mission.plan.pipeline as pipeline

    def no_search(*args, **kwargs):
        raise AssertionError("searched before refusing the budget")

    monkeypatch.setattr(pipeline, "make_plan", no_search)
    for value in ("0", "inf"):
        path = small_mission(tmp_path, tail=f"\n[planner.cc-pomcp]\nc_hat = {value}\n")
        assert main(["plan", str(path), "-o", str(tmp_path / "out"), "--planner", planner, *SMALL]) == 2
        assert "[planner.cc-pomcp]" in one_line(capsys)


# --- item 3: a NaN vertex; item 24: a LinearRing ------------------------------------------------------------


def test_a_nan_coordinate_in_the_land_layer_is_one_line(tmp_path, capsys):
    layer = tmp_path / "nan.geojson"
    layer.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": '
                     '{"type": "Polygon", "coordinates": [[[-64.99, 18.33], [-64.98, NaN], [-64.98, 18.34], '
                     '[-64.99, 18.33]]]}}]}')
    path = small_mission(tmp_path, map_lines=f'land = ["{STT_LAND}", "nan.geojson"]')
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    line = one_line(capsys)
    assert "nan.geojson: map.land[1]" in line and "feature 0 has a vertex that is not a number" in line


def test_a_linear_ring_land_layer_is_one_line_without_gdal_warnings(tmp_path, capsys):
    layer = tmp_path / "ring.geojson"
    layer.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": '
                     '{"type": "LinearRing", "coordinates": [[-64.99, 18.33], [-64.98, 18.33], [-64.98, 18.34], '
                     '[-64.99, 18.33]]}}]}')
    path = small_mission(tmp_path, map_lines='land = ["ring.geojson"]')
    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    assert not shown, [str(w.message) for w in shown]
    line = one_line(capsys)
    assert "ring.geojson: map.land[0]" in line and "LinearRing" in line and "give Polygons" in line


# --- items 4, 18 and 25: the output folder -------------------------------------------------------------------


def test_an_output_path_that_is_a_symlink_loop_is_one_line(tmp_path, capsys):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    assert main(["grid", "stt", "-o", str(tmp_path / "a")]) == 2
    assert "a loop of symbolic links" in one_line(capsys)
    assert main(["grid", "stt", "-o", str(tmp_path / "a" / "sub")]) == 2
    assert "a loop of symbolic links" in one_line(capsys)


def test_a_dangling_symlink_output_is_refused_before_the_work(tmp_path, capsys, monkeypatch):
    import w2l_mission.plan.pipeline as pipeline

    def no_work(*args, **kwargs):
        raise AssertionError("worked before refusing the output folder")

    monkeypatch.setattr(pipeline, "make_plan", no_work)
    (tmp_path / "out").symlink_to(tmp_path / "nowhere")
    assert main(["plan", "stt", "-o", str(tmp_path / "out"), *SMALL]) == 2
    line = one_line(capsys)
    assert "is a symbolic link to" in line and "which does not exist" in line
    assert main(["plan", "stt", "-o", str(tmp_path / "out" / "sub"), *SMALL]) == 2
    assert "which does not exist" in one_line(capsys)


def test_an_output_folder_name_of_240_characters_works(tmp_path, capsys):
    out = tmp_path / ("o" * 240)
    assert main(["grid", "stt", "-o", str(out)]) == 0
    assert (out / "grid.tif").is_file()
    assert main(["grid", "stt", "-o", str(out), "--force"]) == 0   # staged inside it, then beside it
    assert not [p for p in tmp_path.rglob(".*")]


# --- items 9 and 23: not a regular file ---------------------------------------------------------------------


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_mission_file_that_is_a_fifo_is_refused_without_opening_it(tmp_path):
    fifo = tmp_path / "mission.toml"
    os.mkfifo(fifo)
    proc = subprocess.run([sys.executable, "-m", "w2l_mission", "grid", str(fifo), "-o", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=60)    # blocked for ever before
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == (f"w2l grid: error: {fifo}: is not a regular file (a FIFO (named pipe)); give "
                                   "the path of a mission .toml file")


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero here")
def test_an_ais_path_linking_to_dev_zero_is_not_a_regular_file(tmp_path):
    (tmp_path / "ais.nmea").symlink_to("/dev/zero")
    path = small_mission(tmp_path, tail='[map.traffic]\nais = ["ais.nmea"]\nstart = 2024-01-01T00:00:00Z\n'
                                        'end = 2024-01-02T00:00:00Z\n')
    with pytest.raises(W2LError, match=r"map\.traffic\.ais\[0\]: .*zero is not a regular file \(a character device\)"):
        load_mission(path)


# --- item 11: control characters in the name ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["evil\x1b[31mred", "bell\x07", "two\nlines", "nul\x00", "c1\x9b"])
def test_a_name_with_control_characters_is_refused(tmp_path, name):
    path = small_mission(tmp_path, top=f"name = {name!r}".replace("'", '"').replace("\\x", "\\u00"))
    with pytest.raises(W2LError, match=r"small\.toml: name: holds a (control character .* give printable text|NUL)"):
        load_mission(path)


GPX_XSD = REPO / "tests" / "data" / "gpx-1.1.xsd"


@pytest.fixture(scope="module")
def gpx_schema():
    etree = pytest.importorskip("lxml.etree")
    return etree.XMLSchema(etree.parse(str(GPX_XSD)))


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.text(st.characters(), min_size=1, max_size=40).filter(str.strip))
def test_gpx_and_kml_of_any_name_are_well_formed_and_valid(gpx_schema, name):
    """Any Unicode, control characters and lone surrogates included (a program can pass what the mission file
    refuses): the files parse with lxml, the GPX validates against the GPX 1.1 schema, the KML is read by
    fastkml against the KML 2.2 schema, and the name reads back (its unwritable characters as escapes)."""
    from lxml import etree

    from w2l_mission.export.writers import render_gpx, render_kml, xml_text
    from tests.test_export import make_plan

    fastkml = pytest.importorskip("fastkml")
    plan = replace(make_plan(), name=name)
    gpx = etree.fromstring(render_gpx(plan).encode("utf-8"))
    assert gpx_schema.validate(gpx), gpx_schema.error_log.last_error
    expected = xml_text(name).replace("\r\n", "\n").replace("\r", "\n")    # XML's end-of-line handling
    assert gpx.find(".//{http://www.topografix.com/GPX/1/1}name").text == expected
    kml_text = render_kml(plan)
    etree.fromstring(kml_text.encode("utf-8"))
    (document,) = fastkml.kml.KML.parse(io.BytesIO(kml_text.encode("utf-8")), validate=True).features
    assert document.name.strip() == expected.strip()   # fastkml strips the text


# --- item 19: a viewer that is not there --------------------------------------------------------------------


def test_rerun_connect_to_a_dead_port_says_the_files_are_written(tmp_path, capsys):
    import socket

    with socket.socket() as probe:          # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "out"
    code = main(["plan", "stt", "-o", str(out), *SMALL, "--rerun", f"connect=rerun+http://127.0.0.1:{port}/proxy"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 0, err
    assert len(err) == 1 and err[0].startswith("warning: the Rerun viewer at") and "was not reached" in err[0]
    assert "every file is written" in err[0] and "w2l review" in err[0]
    assert (out / "review.rrd").is_file() and (out / "plan.gpx").is_file()


# --- item 21: the memory limit ------------------------------------------------------------------------------


def test_the_memory_refusal_says_the_limit_it_applies():
    with pytest.raises(W2LError) as caught:
        check_fits_memory(10 ** 8, 256, "--runs", None, "runs", available=24 * 10 ** 9)
    assert ("would need about 25.6 GB of memory, more than the 12.0 GB a command may take (50 % of the 24.0 GB "
            "of memory free); give at most 46,875,000") in str(caught.value)


# --- item 22: a depth raster that leaves no water -----------------------------------------------------------


@pytest.mark.parametrize("fill, expected", [(-9999.0, "has no data (nodata or NaN) under any"),
                                            (np.nan, "has no data (nodata or NaN) under any"),
                                            (2.0, "leaves no water cell deep enough")])
def test_a_depth_raster_that_blocks_all_water_is_named(tmp_path, capsys, fill, expected):
    import rasterio
    from affine import Affine

    step, (x0, y0, x1, y1) = 0.0005, (-65.01, 18.30, -64.94, 18.36)
    width, height = round((x1 - x0) / step), round((y1 - y0) / step)
    with rasterio.open(tmp_path / "depth.tif", "w", driver="GTiff", width=width, height=height, count=1,
                       dtype="float32", crs="EPSG:4326", transform=Affine(step, 0, x0, 0, -step, y1),
                       nodata=-9999.0) as dst:
        dst.write(np.full((height, width), fill, dtype="float32"), 1)
    path = small_mission(tmp_path, map_lines=f'land = ["{STT_LAND}"]\ndepth = {{ path = "depth.tif", positive = "down" }}')
    assert main(["grid", str(path), "-o", str(tmp_path / "out")]) == 2
    line = one_line(capsys)
    assert "small.toml: map.depth:" in line and "depth.tif (map.depth)" in line and expected in line
    assert "check the land layer" not in line


# --- item 25: the antimeridian, a folder named like a built-in mission ---------------------------------------


def test_bounds_across_the_antimeridian_get_a_hint(tmp_path):
    path = tmp_path / "fiji.toml"
    path.write_text('start = [179.9, -16.5]\ngoal = [-179.9, -16.4]\nbounds = [179.8, -16.6, -179.8, -16.3]\n'
                    f'[map]\nland = ["{STT_LAND}"]\n')
    with pytest.raises(W2LError, match=r"fiji\.toml: bounds: .*across the antimeridian \(180 degrees\) is not "
                                       r"supported; split it into two missions"):
        load_mission(path)


def test_a_folder_named_like_a_built_in_mission_does_not_shadow_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "stt").mkdir()              # e.g. the output folder of `w2l plan stt -o stt`
    assert resolve_mission("stt") == data_root() / "missions" / BUILTIN_MISSIONS["stt"]
    assert main(["grid", "stt", "-o", "stt", "--force"]) == 0
    assert (tmp_path / "stt" / "grid.tif").is_file()
    # A file of that name is the user's own mission, and is preferred.
    shutil.copy(data_root() / "missions" / "tunnel.toml", tmp_path / "tunnel")
    assert resolve_mission("tunnel") == Path("tunnel")


def test_the_line_for_a_signal_names_it():
    from w2l_mission.signals import interrupted_line

    assert interrupted_line("plan", signal.SIGTERM) == "w2l plan: interrupted (SIGTERM)"


def test_a_plan_under_pomcp_which_has_no_budget_writes_its_report(tmp_path, capsys):
    """Item 2: POMCP's budget is inf (null in report.json); the report said so with a TypeError."""
    out = tmp_path / "out"
    assert main(["plan", "stt", "-o", str(out), "--planner", "pomcp", "--rerun", "none", *SMALL]) == 0
    assert "Budget none." in (out / "report.md").read_text()


def test_a_path_with_a_nul_character_is_one_line(tmp_path):
    """Found by tests/test_fuzz_mission.py: `enc = "\\u0000"` was a ValueError from the path's resolve()."""
    path = small_mission(tmp_path, map_lines=f'land = ["{STT_LAND}"]\nenc = "a\\u0000b"')
    with pytest.raises(W2LError, match=r"small\.toml: map\.enc.*holds a NUL character"):
        load_mission(path)
