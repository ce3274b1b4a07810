"""The package APIs the README lists: every name resolves, and importing a package does not pull a
backend it does not need (``import sensors`` without Mitsuba, ``import studio`` without bpy)."""

from __future__ import annotations

import subprocess
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

BLOCK = (
    "import sys\n"
    "class Block:\n"
    "    def __init__(self, names): self.names = names\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name.split('.')[0] in self.names:\n"
    "            raise ImportError('blocked ' + name)\n"
)


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


@pytest.mark.core
def test_scenes_api():
    import scenes
    from scenes.recipe import load_recipe
    from scenes.sample import SamplingError

    assert scenes.load_recipe is load_recipe and callable(scenes.sample)
    assert issubclass(SamplingError, Exception)  # the module's other names still import
    spec = scenes.sample(scenes.load_recipe(ROOT / "scenes" / "tabletop.toml"), 3, 2)
    assert (spec.dataset_seed, spec.index, spec.recipe) == (3, 2, "tabletop")


@pytest.mark.core
def test_sensors_api_resolves_without_mitsuba():
    code = BLOCK + (
        "sys.meta_path.insert(0, Block(('mitsuba', 'drjit', 'mitransient', 'torch', 'bpy')))\n"
        "import sensors\n"
        "p = sensors.get_preset('vl53l5cx_8x8')\n"
        "assert p.name == 'vl53l5cx_8x8'\n"
        "assert callable(sensors.spad.simulate) and callable(sensors.estimate.estimate_targets)\n"
        "assert callable(sensors.protocols.make_protocol_input)\n"
        "print(sorted(sensors.__all__))\n"
    )
    assert "get_preset" in _run(code)


@pytest.mark.core
def test_sensors_api_simulate_and_imagespace():
    import sensors

    assert isinstance(sensors.simulate, types.ModuleType) and callable(sensors.simulate.simulate_dataset)
    assert callable(sensors.imagespace.get_pipeline)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = sensors.nope


@pytest.mark.core
def test_studio_imports_without_bpy():
    code = BLOCK + (
        "sys.meta_path.insert(0, Block(('bpy', 'torch', 'cv2', 'mitsuba')))\n"
        "import studio, studio.passes_defaults\n"
        "assert studio.__all__ == ['run_batch']\n"
        "try:\n"
        "    studio.run_batch\n"
        "except ImportError as exc:\n"
        "    print('needs', exc)\n"
    )
    assert "needs blocked bpy" in _run(code)


@pytest.mark.core
def test_lazy_packages_list_their_names_before_importing_them():
    code = BLOCK + (
        "sys.meta_path.insert(0, Block(('bpy', 'torch', 'mitsuba')))\n"
        "import frameio, studio, trainer\n"
        "before = set(sys.modules)\n"
        "for pkg in (frameio, studio, trainer):\n"
        "    assert pkg.__all__ == sorted(pkg.__all__) and pkg.__all__, pkg\n"
        "    assert set(pkg.__all__) <= set(dir(pkg)), pkg\n"
        "assert 'write_exr' in dir(frameio) and 'train' in dir(trainer) and 'run_batch' in dir(studio)\n"
        "assert set(sys.modules) == before, 'dir() imported a submodule'\n"
        "ns = {}\n"
        "exec('from frameio import *', ns)\n"
        "assert callable(ns['write_exr']) and callable(ns['read_manifest'])\n"
        "print('ok')\n"
    )
    assert _run(code).strip() == "ok"


@pytest.mark.blender
def test_studio_run_batch_resolves():
    out = _run("import studio, studio.batch\nprint(studio.run_batch is studio.batch.run_batch)\n")
    assert out.strip().splitlines()[-1] == "True"


@pytest.mark.trainer
def test_trainer_api_resolves_and_train_stays_the_function():
    code = (
        "import sys\n"
        "import trainer\n"
        "assert 'torch' not in sys.modules, 'import trainer must not load torch'\n"
        "from trainer.train import TrainConfig\n"  # loads the submodule trainer.train first
        "import trainer.evaluate, trainer.infer, trainer.losses, trainer.preprocess\n"
        "from trainer.models.registry import build_model\n"
        "assert trainer.train is sys.modules['trainer.train'].train, trainer.train\n"
        "assert trainer.build_model is build_model\n"
        "assert trainer.prepare_depth is trainer.preprocess.prepare_depth\n"
        "assert trainer.depth_completion_loss is trainer.losses.depth_completion_loss\n"
        "assert trainer.run_evaluation is trainer.evaluate.run_evaluation\n"
        "assert trainer.DepthCompleter is trainer.infer.DepthCompleter\n"
        "assert TrainConfig.__module__ == 'trainer.train'\n"
        "print(sorted(trainer.__all__))\n"
    )
    out = _run(code)
    assert "DepthCompleter" in out and "train" in out
