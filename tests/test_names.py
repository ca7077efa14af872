"""Files named after user-given names stay inside their folder: traversal and absolute names."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from conftest import shortened
from testbed.media.videos import record_controllers
from testbed.scenarios.names import plain_name
from testbed.study.frontier.campaign import point_folder

HOSTILE = ["../../escape", "/etc/passwd", "..", ".", "a/../../b", "C:\\Windows\\x", "~/x",
           "....//....//x", "", " ", "paper/quiet", ".hidden", "x\x00y", "\u00e9/\u00e9"]


@pytest.mark.parametrize("name", HOSTILE)
def test_a_plain_name_is_one_visible_file_name_inside_the_folder(tmp_path, name) -> None:
    flat = plain_name(name)
    assert flat and "/" not in flat and "\\" not in flat and "\x00" not in flat
    assert flat not in (".", "..") and not flat.startswith(".")
    assert (tmp_path / flat).resolve().parent == tmp_path.resolve()
    assert plain_name(flat) == flat  # the rule is a projection


def test_ordinary_names_keep_their_spelling() -> None:
    for name in ("dsa_mu_task", "mu_cbf@0.0165", "paper+custom", "paper_quick_mu.mp4"):
        assert plain_name(name) == name


@pytest.mark.parametrize("name", ["../../escape", "/tmp/abs", "a/../../b"])
def test_study_folders_and_videos_named_after_hostile_names_stay_under_out(tmp_path,
                                                                          name) -> None:
    out = tmp_path / "out"
    assert point_folder(out, name, 0.01).resolve().is_relative_to(out.resolve())
    scenario = dataclasses.replace(shortened("paper", 0.05), name=name)
    made = record_controllers(scenario, ["pd"], out, size=(32, 24), fps=10.0)
    path = Path(made["pd"][1].path)
    assert path.resolve().parent == out.resolve() and path.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing beside it
