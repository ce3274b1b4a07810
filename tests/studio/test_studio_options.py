"""The render options (``studio.options``) without a command line: ``render_args`` is the parsed
``dtof render`` of the same flags, and builds the same ``BatchConfig`` (no bpy needed)."""

from __future__ import annotations

import argparse

import pytest

from studio.options import add_arguments, config_from_args, render_args

pytestmark = pytest.mark.core


def _parsed(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(list(argv))


def test_render_args_is_the_parse_of_the_same_flags():
    argv = ["--recipe", "scenes/tabletop.toml", "--count", "4", "--seed", "3", "--out", "renders/x"]
    argv += ["--width", "64", "--height", "48", "--samples", "16", "--no-mitsuba"]
    given = render_args(
        recipe="scenes/tabletop.toml",
        count=4,
        seed=3,
        out="renders/x",
        width=64,
        height=48,
        samples=16,
        no_mitsuba=True,
    )
    assert given == _parsed(*argv)
    assert config_from_args(given) == config_from_args(_parsed(*argv))
    assert render_args(out="o") == _parsed("--out", "o")  # every default as the parser's


def test_render_args_refuses_a_name_that_is_no_flag():
    with pytest.raises(TypeError, match="no render option sampels"):
        render_args(out="o", sampels=4)


def test_the_engine_flags_are_the_command_lines():
    """``studio/render.py`` renders in one process; ``dtof render`` adds --engine/--workers."""
    from dtof import render

    parser = argparse.ArgumentParser()
    render.add_arguments(parser)
    ns = parser.parse_args(["--out", "o", "--workers", "2"])
    assert ns.workers == 2 and ns.engine == "local"
    with pytest.raises(SystemExit):
        _parsed("--out", "o", "--workers", "2")


def _recipe_with(tmp_path, renderer_line: str):
    text = open("scenes/tabletop.toml", encoding="utf-8").read()
    assert "\n[recipe]\n" in "\n" + text
    path = tmp_path / "tabletop.toml"
    path.write_text(text.replace("[recipe]\n", f"[recipe]\n{renderer_line}\n", 1), encoding="utf-8")
    return str(path)


def test_a_recipe_chooses_its_renderer_and_the_flag_overrides_it(tmp_path, monkeypatch):
    from studio.mitsuba import renderer as mitsuba_renderer

    monkeypatch.setattr(mitsuba_renderer, "resolve_mitsuba_python", lambda requested: "python3")
    base = ["--count", "1", "--out", str(tmp_path / "out"), "--no-denoise"]
    assert config_from_args(_parsed("--recipe", "scenes/tabletop.toml", *base)).renderer == "cycles"
    chosen = _recipe_with(tmp_path, 'renderer = "mitsuba"')
    cfg = config_from_args(_parsed("--recipe", chosen, *base))
    assert cfg.renderer == "mitsuba" and cfg.mitsuba is not None and cfg.mitsuba.python == "python3"
    cfg = config_from_args(_parsed("--recipe", chosen, *base, "--renderer", "cycles"))
    assert cfg.renderer == "cycles" and cfg.mitsuba is None


def test_a_renderer_the_recipe_misspells_is_refused_naming_the_key(tmp_path):
    from scenes.schema import RecipeError

    bad = _recipe_with(tmp_path, 'renderer = "mitsubaa"')
    with pytest.raises(RecipeError, match=r"tabletop\.toml.*recipe\.renderer.*mitsubaa"):
        config_from_args(_parsed("--recipe", bad, "--count", "1", "--out", str(tmp_path / "o")))


def test_mitsuba_denoise_reaches_the_render_process(tmp_path, monkeypatch):
    from studio.mitsuba import renderer as mitsuba_renderer

    monkeypatch.setattr(mitsuba_renderer, "resolve_mitsuba_python", lambda requested: "python3")
    base = [
        "--recipe",
        "scenes/tabletop.toml",
        "--count",
        "1",
        "--out",
        str(tmp_path / "o"),
        "--renderer",
        "mitsuba",
    ]
    assert config_from_args(_parsed(*base)).mitsuba.denoise_quality is None  # off by default
    cfg = config_from_args(_parsed(*base, "--mitsuba-denoise", "balanced"))
    assert cfg.mitsuba.denoise_quality == "BALANCED" and cfg.mitsuba.denoise_prefilter == "FAST"
    cmd = mitsuba_renderer.camera_render_command(tmp_path, cfg.mitsuba, "AgX", 0, tmp_path / "t.json")
    i = cmd.index("--denoise-quality")
    assert cmd[i : i + 4] == ["--denoise-quality", "BALANCED", "--denoise-prefilter", "FAST"]
    with pytest.raises(SystemExit):
        _parsed(*base, "--mitsuba-denoise", "ultra")
