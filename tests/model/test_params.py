import math

import pytest

from twin.model.params import ParameterError, RobotParams

TABLE_1 = dict(d1=0.13, d2=0.13, r1=0.05, r2=0.05, s1=0.075, s2=0.075, sg1=0.0595, sg2=0.0595, Iw1=0.00407,
               Iw2=0.00407, m1=6.51, m2=6.51, I1=0.103, I2=0.101, L1=0.39, L2=0.41, m=22.0, I=3.65, k1=2.6, k2=2.6)


def test_defaults_are_table_1():
    assert RobotParams().to_dict() == TABLE_1
    assert RobotParams.names() == tuple(TABLE_1)


def test_toml_round_trip(tmp_path):
    p = RobotParams(m=30.0, I=4.2, k1=1.0)
    path = tmp_path / "robot.toml"
    p.to_toml(path)
    assert RobotParams.from_toml(path) == p
    flat = tmp_path / "flat.toml"
    flat.write_text("m = 25.5\nL1 = 0.4\n")
    assert RobotParams.from_toml(flat) == RobotParams(m=25.5, L1=0.4)


@pytest.mark.parametrize("field,value", [("m", 0.0), ("I", -1.0), ("r1", math.nan), ("L2", math.inf), ("Iw2", -0.1),
                                         ("s1", 0.0), ("k2", "two"), ("d1", True)])
def test_invalid_values_name_the_field(field, value):
    with pytest.raises(ParameterError) as info:
        RobotParams(**{field: value})
    assert info.value.field == field
    assert field in str(info.value)


def test_unknown_key_is_rejected(tmp_path):
    with pytest.raises(ParameterError, match="mass"):
        RobotParams.from_dict({"mass": 3.0})
    path = tmp_path / "bad.toml"
    path.write_text("[robot]\nm = 22.0\nwheelbase = 0.8\n")
    with pytest.raises(ParameterError, match="wheelbase"):
        RobotParams.from_toml(path)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nowhere\.toml"):
        RobotParams.from_toml(tmp_path / "nowhere.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("m = = 3")
    with pytest.raises(ValueError, match=r"not valid TOML"):
        RobotParams.from_toml(bad)


def test_replace_validates_and_keeps_the_rest():
    p = RobotParams().replace(m=40.0)
    assert p.m == 40.0 and p.I == 3.65
    with pytest.raises(ParameterError, match="m:"):
        RobotParams().replace(m=-2.0)
