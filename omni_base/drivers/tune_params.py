"""tune's side of the params file: the snippet it prints, the merge ``--save`` does, what is set.

``--save FILE`` merges the snippet into FILE like Klipper's SAVE_CONFIG: the board's gains and
the speed limit into the ``driver:`` section, the wheel loop's bandwidth and the same speed limit
into the ``controller:`` section; existing ``key: value`` lines are replaced in place (their
comments kept), missing ones added, the rest of the file left as it was.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from omni_base.drivers.base_driver import DriverConfig
from omni_base.velocity_loop import VelocityLoopGains

DRIVER_SECTION, CONTROLLER_SECTION, WILDCARD_SECTION = "driver", "controller", "/**"
GAIN_KEYS = ("serial.velocity_loop.kff", "serial.velocity_loop.kp", "serial.velocity_loop.ki")
BANDWIDTH_KEY = "wheel_loop_bandwidth_rad_s"
SPEED_KEY = "max_wheel_speed_rad_s"
# The driver's and the controller's parameter default (a test holds the two equal to it).
DEFAULT_MAX_WHEEL_SPEED_RAD_S = DriverConfig().max_wheel_speed_rad_s
DEFAULT_CONTROLLER_KP = 5.0  # the controller's kp default (paper §5)


def params_snippet(
    gains: VelocityLoopGains, bandwidth_rad_s: float, max_wheel_speed_rad_s: float | None = None
) -> str:
    """The YAML lines that make the next launch use these gains and this speed limit."""
    lines = []
    for node, values in snippet_values(gains, bandwidth_rad_s, max_wheel_speed_rad_s).items():
        lines += [f"{node}:", "  ros__parameters:"]
        lines += [f"    {key}: {_yaml_value(value)}" for key, value in values.items()]
    return "\n".join(lines) + "\n"


def snippet_values(
    gains: VelocityLoopGains, bandwidth_rad_s: float, max_wheel_speed_rad_s: float | None = None
) -> dict[str, dict[str, bool | float]]:
    """Section → key → value of the snippet (no speed limit when ``max_wheel_speed_rad_s`` is
    None)."""
    driver: dict[str, bool | float] = {
        "serial.velocity_loop.set_gains": True,
        GAIN_KEYS[0]: round(gains.kff, 4),
        GAIN_KEYS[1]: round(gains.kp, 4),
        GAIN_KEYS[2]: round(gains.ki, 4),
    }
    controller: dict[str, bool | float] = {BANDWIDTH_KEY: round(bandwidth_rad_s, 1)}
    if max_wheel_speed_rad_s is not None:
        driver[SPEED_KEY] = round(max_wheel_speed_rad_s, 3)
        controller[SPEED_KEY] = round(max_wheel_speed_rad_s, 3)
    return {DRIVER_SECTION: driver, CONTROLLER_SECTION: controller}


@dataclass
class FileSettings:
    """What a params file sets that tune judges: the speed limits (where → value) and the
    controller's largest K_p (None: not set)."""

    speed_limits: dict[str, float] = field(default_factory=dict)
    explicit_speed_limits: dict[str, float] = field(default_factory=dict)  # set in the file
    controller_kp: float | None = None


def read_settings(path: str | Path) -> FileSettings:
    """The driver's and controller's ``max_wheel_speed_rad_s`` a launch with ``path`` runs with
    (its node sections, else ``/**``, else the parameter's default) and the controller's kp.

    A file that does not exist yet gives the defaults; one that is not a params file raises
    ValueError.
    """
    import yaml

    path = Path(path)
    settings = FileSettings()
    data: object = {}
    if path.exists():
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a params file maps node names to 'ros__parameters'")

    def params(node: str) -> dict:
        got = (data.get(node) or {}) if isinstance(data.get(node), dict) else {}
        values = got.get("ros__parameters") or {}
        return values if isinstance(values, dict) else {}

    wildcard = params(WILDCARD_SECTION)
    for node in (DRIVER_SECTION, CONTROLLER_SECTION):
        own = params(node)
        where = f"{path} {node}: {SPEED_KEY}"
        value = own.get(SPEED_KEY, wildcard.get(SPEED_KEY))
        if _number(value):
            settings.speed_limits[where] = float(value)
            settings.explicit_speed_limits[where] = float(value)
        else:
            settings.speed_limits[f"{where} (not set: the default)"] = DEFAULT_MAX_WHEEL_SPEED_RAD_S
    kp = params(CONTROLLER_SECTION).get("kp", wildcard.get("kp"))
    if isinstance(kp, list | tuple) and kp and all(_number(v) for v in kp):
        settings.controller_kp = max(float(v) for v in kp)
    elif _number(kp):
        settings.controller_kp = float(kp)
    return settings


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def speed_limit_to_save(path: str | Path, safe_rad_s: float) -> float:
    """The limit ``--save`` writes into both sections: the safe one, or a lower one the file
    already sets (it is safe too; both sections then agree)."""
    explicit = read_settings(path).explicit_speed_limits.values()
    return min([safe_rad_s, *(v for v in explicit if v > 0.0)])


def merge_params_text(text: str, sections: Mapping[str, Mapping[str, bool | float]]) -> str:
    """``text`` (a params file) with these keys set in these nodes' ``ros__parameters``.

    Keys already there (as ``key: value`` lines) get the new value, comments kept; missing keys
    are added under the section's ``ros__parameters:``; a missing section is appended. Like
    Klipper's SAVE_CONFIG, the rest of the file is left as it was.
    """
    lines = text.splitlines()
    for node, values in sections.items():
        start, end = _section(lines, node)
        if start is None:
            if lines and lines[-1].strip():
                lines.append("")
            lines += [f"{node}:", "  ros__parameters:"]
            lines += [f"    {k}: {_yaml_value(v)}" for k, v in values.items()]
            continue
        params = next(
            (i for i in range(start + 1, end) if lines[i].strip() == "ros__parameters:"), None
        )
        if params is None:
            lines.insert(start + 1, "  ros__parameters:")
            params, end = start + 1, end + 1
        indent = "    "
        for i in range(params + 1, end):
            if lines[i].strip() and not lines[i].lstrip().startswith("#"):
                indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
                break
        insert_at = params + 1
        for key, value in values.items():
            pattern = re.compile(rf"^(\s+){re.escape(key)}:\s*([^#]*?)(\s*#.*)?$")
            for i in range(params + 1, end):
                m = pattern.match(lines[i])
                if m:
                    comment = m.group(3) or ""
                    lines[i] = f"{m.group(1)}{key}: {_yaml_value(value)}{comment}"
                    break
            else:
                lines.insert(insert_at, f"{indent}{key}: {_yaml_value(value)}")
                insert_at += 1
                end += 1
    return "\n".join(lines) + "\n"


def _section(lines: list[str], node: str) -> tuple[int | None, int]:
    start = next((i for i, line in enumerate(lines) if line.rstrip() == f"{node}:"), None)
    if start is None:
        return None, len(lines)
    end = len(lines)
    for i in range(start + 1, len(lines)):
        line = lines[i]
        if line and not line[0].isspace() and not line.startswith("#"):
            end = i
            break
    return start, end


def _flatten(tree: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    """``{a: {b: 1}}`` → ``{"a.b": 1}``: the names rcl gives nested parameters."""
    flat: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def _yaml_value(value: bool | float) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:g}" if abs(value) >= 1e-4 or value == 0 else repr(value)


def save_params(
    path: str | Path,
    gains: VelocityLoopGains,
    bandwidth_rad_s: float,
    max_wheel_speed_rad_s: float | None = None,
) -> None:
    """Merge the snippet into ``path`` (created if missing) and check it reads back."""
    import yaml

    path = Path(path)
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    wanted = snippet_values(gains, bandwidth_rad_s, max_wheel_speed_rad_s)
    merged = merge_params_text(text, wanted)
    data = yaml.safe_load(merged) or {}
    for node, values in wanted.items():
        got = (data.get(node) or {}).get("ros__parameters") or {}
        nested = _flatten({k: v for k, v in got.items() if isinstance(v, dict)})
        for key, value in values.items():
            if got.get(key) != value or key in nested:
                raise ValueError(
                    f"{path}: could not set {node}: {key} (is it nested under another key?); "
                    "add the printed snippet by hand"
                )
    path.write_text(merged, encoding="utf-8")
