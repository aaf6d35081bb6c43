"""The parameter table: defaults build valid core configs, bad values are rejected with a reason."""

from __future__ import annotations

import math

import pytest

from omni_base.nodes.plumbing import parameter_spec as ps


def all_values() -> dict:
    values = ps.defaults(ps.SIM_DRIVER_NODE_PARAMS)
    values.update(ps.defaults(ps.CONTROLLER_PARAMS))
    return values


def test_node_tables_have_unique_names_and_typed_non_empty_defaults():
    for table in (ps.CONTROLLER_NODE_PARAMS, ps.SIM_DRIVER_NODE_PARAMS):
        specs = ps.specs_by_name(table)
        assert all(s.type_name for s in specs.values())


def test_defaults_are_the_papers_and_build_core_configs():
    v = all_values()
    g = ps.geometry_from_values(v)
    assert (g.wheel_radius_m, g.base_radius_m) == (0.05, 0.23)
    assert g.wheel_angles_rad == pytest.approx((0.0, 2 * math.pi / 3, 4 * math.pi / 3), abs=1e-15)
    c = ps.controller_config_from_values(v)
    assert c.kp == (5.0, 5.0, 5.0) and c.ki == (0.2, 0.2, 0.2)
    assert c.heading_tolerance_rad == pytest.approx(math.radians(1.0), abs=1e-15)
    assert ps.encoder_from_values(v).counts_per_wheel_rev == 1200.0
    assert ps.plant_config_from_values(v).encoder == ps.encoder_from_values(v)
    assert ps.frames_from_values(v).odom == "odom"
    ps.covariance_from_values(v)
    assert ps.joint_names_from_values(v, 3)[0] == "wheel_1_joint"
    assert ps.initial_pose_from_values(v) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ("name", "value", "build"),
    [
        ("kp", (5.0, 5.0), ps.controller_config_from_values),
        ("kp", (5.0, math.nan, 5.0), ps.controller_config_from_values),
        ("ki", (0.2, -0.1, 0.2), ps.controller_config_from_values),
        ("law", "bang-bang", ps.controller_config_from_values),
        ("wheel_signs", (1, 1), ps.geometry_from_values),
        ("wheel_signs", (1, 0, 1), ps.geometry_from_values),
        ("wheel_angles_deg", (0.0, 0.0, 0.0), ps.geometry_from_values),
        ("wheel_angles_deg", (0.0, math.inf, 240.0), ps.geometry_from_values),
        ("encoder_decoding_factor", 3, ps.encoder_from_values),
        ("encoder_counter_bits", 20, ps.encoder_from_values),
        ("pose_covariance_diagonal", (1.0,) * 5, ps.covariance_from_values),
        ("odom_frame_id", "", ps.frames_from_values),
        ("base_frame_id", "odom", ps.frames_from_values),
        ("plant", "quantum", ps.plant_config_from_values),
    ],
)
def test_bad_values_raise_value_error(name, value, build):
    v = all_values()
    v[name] = value
    with pytest.raises(ValueError):
        build(v)


def test_joint_names_must_match_wheels_and_be_distinct():
    v = all_values()
    with pytest.raises(ValueError, match="3 distinct names"):
        ps.joint_names_from_values({**v, "wheel_joint_names": ("a", "a", "b")}, 3)
    with pytest.raises(ValueError, match="4 distinct names"):
        ps.joint_names_from_values(v, 4)


def test_scalar_ranges_checked_like_rclpy():
    v = all_values()
    ps.check_scalar_ranges(ps.CONTROLLER_NODE_PARAMS, v)
    with pytest.raises(ValueError, match="odom_timeout_s"):
        ps.check_scalar_ranges(ps.CONTROLLER_NODE_PARAMS, {**v, "odom_timeout_s": 0.0})


def test_spec_rejects_mutable_or_empty_defaults():
    with pytest.raises(TypeError):
        ps.ParamSpec("x", [1.0], "d")
    with pytest.raises(ValueError):
        ps.ParamSpec("x", (), "d")
    with pytest.raises(ValueError):
        ps.ParamSpec("x", 1.0, "d", minimum=0.0)


def test_integers_where_doubles_are_declared_become_doubles_both_ways():
    """`kp: [6, 6, 6]` in a params file, as `ros2 param set ... "[4, 4, 4]"`."""
    import array

    specs = ps.specs_by_name(ps.CONTROLLER_NODE_PARAMS)
    assert ps.integers_as_declared_double(specs["kp"], [6, 6, 6]) == [6.0, 6.0, 6.0]
    assert ps.integers_as_declared_double(specs["kp"], array.array("q", [4, 4, 4])) == [4.0] * 3
    assert ps.integers_as_declared_double(specs["odom_timeout_s"], 1) == 1.0
    assert ps.integers_as_declared_double(specs["kp"], [6.0, 6.0, 6.0]) is None  # already right
    assert ps.integers_as_declared_double(specs["kp"], [True, 1, 1]) is None  # bools stay bad
    assert ps.integers_as_declared_double(specs["kp"], "666") is None
    assert ps.integers_as_declared_double(specs["law"], 1) is None  # not a double parameter
    shared = ps.specs_by_name(ps.SHARED_PARAMS)
    assert ps.integers_as_declared_double(shared["wheel_signs"], [1, 1, 1]) is None  # integers


def test_frame_prefix_is_prepended_to_both_frames():
    values = {**ps.defaults(ps.SHARED_PARAMS), "frame_prefix": "robot1/"}
    frames = ps.frames_from_values(values)
    assert (frames.odom, frames.base) == ("robot1/odom", "robot1/base_footprint")
    with pytest.raises(ValueError, match="frame_prefix"):
        ps.frames_from_values({**values, "frame_prefix": "/robot1/"})


def test_changes_are_logged_in_one_form_whatever_rclpy_hands_over():
    """The log showed `'kp': array('d', …)` for some changes, lists for others."""
    import array

    from omni_base.nodes.plumbing.parameter_spec import describe_changes

    from_set = describe_changes({"kp": array.array("d", [6.0, 6.0, 6.0]), "law": "saturated"})
    from_file = describe_changes({"kp": [6.0, 6.0, 6.0], "law": "saturated"})
    assert from_set == from_file == 'kp=[6.0, 6.0, 6.0], law="saturated"'
    assert (
        describe_changes({"cmd_vel_stamped": False, "seed": 3}) == "cmd_vel_stamped=false, seed=3"
    )
