"""Presets as files: :func:`preset_from_dict` (a plain dict as read from TOML/JSON, optionally
on top of a built-in ``base``), :func:`load_preset` (a .toml / .json file), :func:`preset_to_toml`
(a template for your own sensor) and :func:`resolve_preset` (a built-in name or a file)."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

from .builtin import get_preset, list_presets
from .schema import SECTIONS, SensorPreset, from_plain_dict
from .validate import PresetError


def preset_from_dict(data: dict[str, Any], base: SensorPreset | str | None = None) -> SensorPreset:
    """Build and validate a preset from a plain dict (as read from TOML/JSON).

    With ``base`` (a preset or built-in name; or a key ``base = "vl53l5cx_8x8"`` in ``data``),
    ``data`` only needs the fields that differ: sections are merged field by field.
    Raises PresetError naming the field at fault (unknown keys included)."""
    data = dict(data)
    base = data.pop("base", base)
    if base is not None:
        base_dict = (get_preset(base) if isinstance(base, str) else base).to_dict()
        for key, value in data.items():
            if key in SECTIONS and isinstance(value, dict):
                if not isinstance(base_dict.get(key), dict):
                    raise PresetError(f"{key}: not a section")
                base_dict[key] = {**base_dict[key], **value}
            else:
                base_dict[key] = value
        data = base_dict
    return from_plain_dict(SensorPreset, data, "")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else json.dumps("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are valid TOML basic strings
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise PresetError(f"cannot write {type(v).__name__} value {v!r} to TOML")


def preset_to_toml(preset: SensorPreset) -> str:
    """The preset as a TOML document that :func:`load_preset` reads back to an equal preset
    (a template for your own sensor)."""
    d = preset.to_dict()
    lines = [f"# dToF sensor preset '{preset.name}' (units in field names; see docs/sensors.md)"]
    for key, value in d.items():
        if not isinstance(value, dict):
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in d.items():
        if isinstance(value, dict):
            lines.append("")
            lines.append(f"[{key}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in value.items())
    return "\n".join(lines) + "\n"


def load_preset(path: str | Path) -> SensorPreset:
    """Load a preset from a .toml or .json file (see docs/sensors.md for the layout)."""
    path = Path(path)
    kind = path.suffix[1:].upper()
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise PresetError(f"{path}: cannot read preset file ({exc})") from None
    except UnicodeDecodeError as exc:  # a ValueError, not ours: it would end in a traceback
        raise PresetError(
            f"{path}: not a {kind} text file (byte {exc.object[exc.start]:#04x} at offset {exc.start} "
            "is not UTF-8)"
        ) from None
    try:
        data = tomllib.loads(text) if kind == "TOML" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise PresetError(f"{path}: not valid {kind} ({exc})") from None
    if not isinstance(data, dict):
        raise PresetError(f"{path}: expected a table of preset fields, found a {type(data).__name__}")
    try:
        return preset_from_dict(data)
    except PresetError as exc:
        raise PresetError(f"{path}: {exc}") from None


def resolve_preset(name_or_path: str | Path | SensorPreset) -> SensorPreset:
    """A preset from a built-in name, a path to a .toml/.json file, or a preset (returned as is)."""
    if isinstance(name_or_path, SensorPreset):
        return name_or_path
    s = str(name_or_path)
    if s in list_presets():
        return get_preset(s)
    if s.lower().endswith((".toml", ".json")):
        return load_preset(s)
    return get_preset(s)  # raises with the list of valid names
