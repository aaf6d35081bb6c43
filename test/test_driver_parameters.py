"""The driver node's parameter table and builders (pure: no rclpy), and its params-file section."""

from __future__ import annotations

from pathlib import Path

import pytest

from omni_base.drivers.daq_backend import DaqConfigError
from omni_base.nodes.plumbing import parameter_spec as ps
from omni_base.nodes.plumbing.driver_parameters import (
    DRIVER_NODE_PARAMS,
    backend_from_values,
    check_backend_values,
    daq_config_from_values,
    driver_config_from_values,
    serial_config_from_values,
)
from omni_base.nodes.plumbing.params_file import load, node_parameters

CONFIG = Path(__file__).resolve().parents[1] / "config" / "omni_base.yaml"


def test_every_parameter_is_described_and_unique() -> None:
    specs = ps.specs_by_name(DRIVER_NODE_PARAMS)  # raises on duplicates
    assert all(s.description for s in specs.values())
    assert specs["backend"].read_only and not specs["command_timeout_s"].read_only


def test_defaults_build_every_config() -> None:
    values = ps.defaults(DRIVER_NODE_PARAMS)
    assert backend_from_values(values) == "serial"
    assert driver_config_from_values(values).command_timeout_s == 0.5
    serial_cfg = serial_config_from_values(values)
    assert (serial_cfg.port, serial_cfg.counter_bits) == ("/dev/ttyUSB0", 32)
    with pytest.raises(DaqConfigError, match=r"'daq.counter_byte_offsets' needs 3 wheels × 4"):
        daq_config_from_values(values)  # 32-bit encoders need 4 byte offsets per wheel
    daq = daq_config_from_values({**values, "encoder_counter_bits": 16})
    assert daq.counter_byte_offsets == ((0, 1), (2, 4), (5, 6))
    with pytest.raises(ValueError, match="'backend' must be one of"):
        backend_from_values({"backend": "can"})


def test_params_file_driver_section_is_declared_typed_and_valid() -> None:
    document = load(CONFIG)
    specs = ps.specs_by_name(DRIVER_NODE_PARAMS)
    values = node_parameters(document, "driver")
    unknown = sorted(set(values) - set(specs))
    assert not unknown, f"parameters in the YAML that the driver does not declare: {unknown}"
    for name, value in values.items():
        default = specs[name].default
        kind = type(default[0]) if isinstance(default, tuple) else type(default)
        items = value if isinstance(default, tuple) else [value]
        assert all(type(v) is kind for v in items), f"driver.{name}={value!r} is not {kind}"
    merged = {**ps.defaults(DRIVER_NODE_PARAMS), **values}
    ps.check_scalar_ranges(DRIVER_NODE_PARAMS, merged)
    serial_config_from_values(merged)
    driver_config_from_values(merged)
    daq_config_from_values({**merged, "encoder_counter_bits": 16})
    check_backend_values(merged)
    check_backend_values({**merged, "backend": "daq", "encoder_counter_bits": 16})
    controller = node_parameters(document, "controller")
    assert merged["max_wheel_speed_rad_s"] == controller["max_wheel_speed_rad_s"]


DAQ = {**ps.defaults(DRIVER_NODE_PARAMS), "backend": "daq", "encoder_counter_bits": 16}


def test_defaults_pass_the_cross_field_rules_and_match_the_controller() -> None:
    check_backend_values(ps.defaults(DRIVER_NODE_PARAMS))
    check_backend_values(DAQ)
    assert ps.defaults(DRIVER_NODE_PARAMS)["max_wheel_speed_rad_s"] == 30.0
    assert driver_config_from_values(DAQ).max_wheel_speed_rad_s == 30.0


def test_the_da_card_refuses_a_disabled_host_watchdog() -> None:
    # Also what a live `ros2 param set /driver command_timeout_s 0.0` is validated with.
    with pytest.raises(ValueError, match=r"'command_timeout_s' must be > 0 with backend daq"):
        check_backend_values({**DAQ, "command_timeout_s": 0.0})
    check_backend_values({**ps.defaults(DRIVER_NODE_PARAMS), "command_timeout_s": 0.0})


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        # 0.3 V per rad/s × 40 rad/s = 12 V > 10 V; or a 0.5 V offset on top of 9 V at 31 rad/s.
        ({"max_wheel_speed_rad_s": 40.0}, r"wheel 1 .* needs 12.000 V .*'daq.output_limit_v' is"),
        ({"daq.offset_v": (0.0, 0.5, 0.0), "daq.output_limit_v": 9.2}, r"wheel 2 .* 9.500 V"),
        ({"daq.volts_per_rad_s": (0.3, 0.3, -0.5)}, r"wheel 3 .* 15.000 V"),
    ],
)
def test_the_da_card_output_limit_bounds_the_speed_limit(changes: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        check_backend_values({**DAQ, **changes})


def test_serial_timing_rules() -> None:
    values = ps.defaults(DRIVER_NODE_PARAMS)
    # 20 Hz timer: a 100 ms board watchdog is two periods, one late tick and the motors stop.
    with pytest.raises(ValueError, match=r"'serial.board_watchdog_s' \(0.1 s\) must be at least 3"):
        check_backend_values({**values, "rate_hz": 20.0, "serial.board_watchdog_s": 0.1})
    check_backend_values({**values, "rate_hz": 20.0, "serial.board_watchdog_s": 0.15})
    with pytest.raises(ValueError, match=r"'serial.link_timeout_s' \(0.2 s\) must be at least 5"):
        check_backend_values(
            {**values, "serial.report_period_s": 0.05, "serial.link_timeout_s": 0.2}
        )


def test_default_board_gains_are_d10_on_the_reference_base_and_the_controller_knows_them():
    """With nothing configured the driver sends the gains placed on the
    reference base (not the firmware's bench-motor ones), and the controller's cascade check
    is told the bandwidth they give there."""
    import numpy as np

    from omni_base.kinematics import BaseGeometry
    from omni_base.nodes.plumbing import driver_parameters as dp
    from omni_base.nodes.plumbing import parameter_spec as ps
    from omni_base.sim.dynamics import DynamicPlantConfig, DynamicsCore, tuned_velocity_gains
    from omni_base.wheel_plant import WheelPlant, cascade_warning, closed_loop_bandwidth

    config = DynamicPlantConfig()
    assert tuned_velocity_gains(BaseGeometry(), config) == dp.VELOCITY_LOOP_DEFAULTS
    values = {**ps.defaults(dp.DRIVER_NODE_PARAMS)}
    assert dp.serial_config_from_values(values).velocity_gains == dp.VELOCITY_LOOP_DEFAULTS
    values["serial.velocity_loop.set_gains"] = False
    assert dp.serial_config_from_values(values).velocity_gains is None
    core = DynamicsCore(BaseGeometry(), config, np.zeros((1, 3)), lambda t, m: np.zeros_like(t))
    g_inv = np.linalg.pinv(core.G[0])
    inertia = float(np.linalg.eigvalsh(g_inv.T @ core.M[0] @ g_inv).max())
    damping = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    plant = WheelPlant(config.stall_torque_nm / damping, inertia / damping)
    bandwidth = closed_loop_bandwidth(plant, dp.VELOCITY_LOOP_DEFAULTS)
    controller = ps.defaults(ps.CONTROLLER_PARAMS)
    assert controller["wheel_loop_bandwidth_rad_s"] == round(bandwidth, 1)
    assert cascade_warning(controller["kp"], controller["wheel_loop_bandwidth_rad_s"]) is None
