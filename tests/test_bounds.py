"""Absurd values get bounds with units, and the messages say what is actually wrong (issue 11, items 6-8)."""

from pathlib import Path

import numpy as np
import pytest
from affine import Affine
from pyproj import CRS

from test_config import real
from w2l_mission.cli import main
from w2l_mission.config import load_mission, mission_from_dict
from w2l_mission.errors import W2LError
from w2l_mission.resources import format_bytes
from w2l_mission.geo.grid import GridMap
from w2l_mission.geo.rasterize import check_memory

REPO = Path(__file__).resolve().parent.parent
STT = (REPO / "missions" / "stt.toml").read_text()
MAPS = (REPO / "maps" / "stt").as_posix()


def stt_mission(tmp_path: Path, text: str = STT, name: str = "m.toml", encoding: str = "utf-8") -> Path:
    path = tmp_path / name
    path.write_text(text.replace('"../maps/stt/', f'"{MAPS}/'), encoding=encoding)
    return path


def one_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("changes, fragments", [
    ({"planner": {"cc-pomcp": {"c_hat": 2}}}, ["planner.cc-pomcp.c_hat", "in [0, 1]", "got 2"]),
    ({"vehicle": {"speed_m_s": 1e-300}}, ["vehicle.speed_m_s", "in [0.05, 20] m/s"]),
    ({"vehicle": {"transit_depth_m": 1e7}}, ["vehicle.transit_depth_m", "in [0, 11000] m"]),
    ({"planner": {"particles": 10 ** 15}}, ["planner.particles", "would need about", "PB of memory", "give at most"]),
    ({"planner": {"pomcp": {"simulations": 10 ** 15}}}, ["planner.pomcp.simulations", "would need about"]),
])
def test_absurd_mission_values_are_refused_with_units(changes, fragments):
    with pytest.raises(W2LError) as info:
        mission_from_dict(real(**changes), source=Path("m.toml"), folder=Path("/tmp"))
    for fragment in fragments:
        assert fragment in str(info.value), str(info.value)


def test_pomcp_keeps_an_infinite_budget():
    mission = mission_from_dict(real(planner={"pomcp": {"c_hat": float("inf")}}), source=Path("m.toml"),
                                folder=Path("/tmp"))
    assert mission.planners["pomcp"].search.c_hat == float("inf")


def test_an_empty_land_list_is_refused():
    data = real()
    data["map"] = {"land": [], "no_surface": ["x.geojson"]}
    with pytest.raises(W2LError, match=r"map\.land: is an empty list"):
        mission_from_dict(data, source=Path("m.toml"), folder=Path("/tmp"))


@pytest.mark.parametrize("argv, fragments", [
    (["run", "training", "--c-hat", "2"], ["--c-hat", "in [0, 1]"]),
    (["run", "training", "--particles", str(10 ** 15)], ["--particles", "would need about", "give at most"]),
    (["plan", "stt", "-o", "X", "--simulations", str(10 ** 15)], ["--simulations", "would need about"]),
    (["plan", "stt", "-o", "X", "--runs", str(10 ** 15)], ["--runs", "would need about"]),
    (["study", "-o", "X", "--particles", str(10 ** 15)], ["--particles", "would need about"]),
])
def test_absurd_options_are_refused_before_any_work(tmp_path, capsys, monkeypatch, argv, fragments):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    line = one_error(capsys)
    for fragment in fragments:
        assert fragment in line, line
    assert not (tmp_path / "X").exists()


def test_start_equal_to_goal_says_so(tmp_path, capsys):
    text = STT.replace("goal = [-64.963, 18.333]", "goal = [-64.978, 18.343]")
    assert main(["grid", str(stt_mission(tmp_path, text)), "-o", str(tmp_path / "out")]) == 2
    line = one_error(capsys)
    assert "goal: is in the same cell as the start" in line and "(N, 2)" not in line


def test_a_huge_cell_size_is_named_not_no_navigable_water(tmp_path, capsys):
    text = STT.replace("cell_size_m = 50.0", "cell_size_m = 1e9")
    assert "cell_size_m = 1e9" in text
    assert main(["grid", str(stt_mission(tmp_path, text)), "-o", str(tmp_path / "out")]) == 2
    line = one_error(capsys)
    assert "cell_size_m: 1e+09 m cells leave fewer than 3 cells across" in line and "navigable" not in line


def test_whole_world_bounds_are_named_not_the_start(tmp_path, capsys):
    lines = [ln for ln in STT.splitlines() if not ln.startswith("bounds")]
    text = "\n".join(lines).replace("start =", "bounds = [-180, -90, 180, 90]\nstart =", 1)
    assert main(["grid", str(stt_mission(tmp_path, text)), "-o", str(tmp_path / "out")]) == 2
    line = one_error(capsys)
    assert "bounds: span 360 x 180 degrees" in line and "outside" not in line


def test_a_byte_order_mark_is_accepted(tmp_path):
    mission = load_mission(stt_mission(tmp_path, STT, encoding="utf-8-sig"))
    assert mission.name


def test_memory_sizes_read_as_numbers_a_person_can_read():
    assert format_bytes(13818127534204049408 * 1e9) == "more than 1,000 EB"
    assert format_bytes(2.5e15) == "2.5 PB" and format_bytes(3e9) == "3.0 GB"
    with pytest.raises(W2LError) as info:
        check_memory(10 ** 9, 10 ** 9, max_cells=10 ** 30, available=16 * 10 ** 9)
    assert "about 500.0 EB" in str(info.value) and "16.0 GB" in str(info.value)


def test_a_grid_at_the_pole_gets_its_picture(tmp_path):
    from w2l_mission.geo.picture import save_map_png

    # 10 km round the North Pole in the NSIDC polar stereographic CRS: the corners' longitudes do not
    # increase left to right (before: "math domain error" in the picture's ticks).
    grid = GridMap(classes=np.zeros((10, 10), np.int8), transform=Affine(1000, 0, -5000, 0, -1000, 5000),
                   crs=CRS.from_epsg(3413), cell_size=1000.0, name="pole")
    path = np.array([[5, c] for c in range(2, 8)])
    assert save_map_png(grid, tmp_path / "pole.png", path).stat().st_size > 0
