"""A URDF is the file it names now (issue 29): edited in a running process,
or named by a relative path after ``os.chdir``, it is loaded anew, and a
recorded ``robot.urdf_sha256`` refuses the edited file. (The process-wide
cache of loaded arms was keyed on the path string: the second load returned
the first file's arm and its hash.)"""

from __future__ import annotations

import os

import numpy as np
import pytest

import puma_mpc as pm
from conftest import REPO

Q = np.array([0.1, -1.2, 1.5, -1.9, -1.57, 0.3])
UR5 = (REPO / "data" / "robots" / "ur5.urdf").read_text()
# The UR5's forearm: 2.275 kg.
FOREARM = '<mass value="2.275"/>'


def heavier(kg: float) -> str:
    text = UR5.replace(FOREARM, f'<mass value="{kg}"/>', 1)
    assert text != UR5
    return text


def test_an_edited_urdf_is_loaded_anew(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(UR5)
    before = pm.Robot(str(path)).gravity(Q)
    np.testing.assert_array_equal(before, pm.Robot(str(REPO / "data/robots/ur5.urdf")).gravity(Q))
    path.write_text(heavier(5.0))
    after = pm.Robot(str(path)).gravity(Q)
    # A heavier forearm loads the shoulder and elbow more (and the wrist
    # joints, which it does not ride on, not at all).
    assert abs(after[1]) > abs(before[1]) + 1.0, (before, after)
    np.testing.assert_array_equal(after[3:], before[3:])


def test_a_relative_path_is_the_file_in_the_current_directory(tmp_path):
    for name, kg in (("a", 2.0), ("b", 6.0)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "arm.urdf").write_text(heavier(kg))
    os.chdir(tmp_path / "a")
    a = pm.Robot("arm.urdf").gravity(Q)
    os.chdir(tmp_path / "b")
    b = pm.Robot("arm.urdf").gravity(Q)
    assert abs(b[1]) > abs(a[1]) + 1.0, (a, b)


def test_the_recorded_hash_refuses_an_edited_file(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(UR5)
    config = {
        "run": {"duration": 0.05},
        "reference": {"file": str(REPO / "data" / "ur5_steps.csv")},
        "robot": {"urdf": str(path), "tip": "wrist_3_link"},
    }
    run = pm.simulate(config=config)
    recorded = run.config["robot"]["urdf_sha256"]
    assert len(recorded) == 64
    path.write_text(heavier(5.0))
    with pytest.raises(ValueError) as e:
        pm.simulate(config=run.config)
    assert "robot.urdf_sha256" in str(e.value) and "changed" in str(e.value), str(e.value)
    # Without the recorded hash, the new file is run and recorded.
    config_now = dict(run.config)
    config_now["robot"] = {k: v for k, v in run.config["robot"].items() if k != "urdf_sha256"}
    again = pm.simulate(config=config_now)
    assert again.config["robot"]["urdf_sha256"] != recorded
