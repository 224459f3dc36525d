"""The error tree: bad input is a MissionError carrying the file and the field, 'no schedule' is NoSchedule,
both W2LError (one line, exit 2); the message reads as `input_error` always wrote it."""

from __future__ import annotations

import numpy as np
import pytest

from w2l_mission.errors import MissionError, NoSchedule, OutputError, W2LError, input_error
from w2l_mission.geo.grid import LAND, WATER, GridMap
from w2l_mission.geo.path import snap_to_navigable
from w2l_mission.scenario import load_scenario


def test_a_mission_error_carries_its_file_and_field_and_reads_as_one_line():
    exc = input_error("m.toml", "start", "lies on land; move it into water")
    assert isinstance(exc, MissionError) and isinstance(exc, W2LError) and isinstance(exc, ValueError)
    assert (exc.source, exc.field, exc.detail) == ("m.toml", "start", "lies on land; move it into water")
    assert str(exc) == "m.toml: start: lies on land; move it into water"
    assert str(input_error(None, "goal", "x")) == "goal: x" and str(input_error("--runs", None, "y")) == "--runs: y"
    assert str(input_error("", "", "z")) == "z" and input_error("", "", "z").source is None
    assert exc.exit_code == 2 and NoSchedule("n").exit_code == 2 and OutputError("o").exit_code == 1
    assert not isinstance(NoSchedule("n"), MissionError)


def test_located_names_the_file_only_where_the_error_named_none():
    bare = input_error(None, "start", "outside the map")
    located = bare.located("m.toml")
    assert (located.source, located.field, str(located)) == ("m.toml", "start", "m.toml: start: outside the map")
    assert input_error("a.toml", "goal", "x").located("b.toml").source == "a.toml"
    assert bare.located(None) is bare


def test_a_path_stage_error_names_the_field_and_the_scenario_adds_the_mission_file(tmp_path):
    classes = np.full((5, 5), WATER, dtype=np.int8)
    classes[2, 2] = LAND
    with pytest.raises(MissionError) as caught:
        snap_to_navigable(GridMap.synthetic(classes), (9, 0), 5.0, "goal")
    assert caught.value.field == "goal" and caught.value.source is None
    from test_grid_cli import mission   # the St. Thomas mission with its start moved far onto land

    path = mission(tmp_path, **{"start = [-64.978, 18.343]": "start = [-64.975, 18.350]"})
    with pytest.raises(MissionError) as caught:
        load_scenario(path)
    assert caught.value.field == "start" and caught.value.source.endswith("m.toml")
    assert str(caught.value).startswith(f"{caught.value.source}: start: ")
