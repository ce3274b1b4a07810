"""Depth-completion model of the paper (dual-branch ViT with masked joint attention, DPT decoder),
its losses, training, evaluation, baselines and inference. torch + numpy + cv2 + sensors core.

API (each imported when first used, so ``import trainer`` alone does not load torch):
:func:`build_model`, :func:`prepare_depth`, :func:`depth_completion_loss`, :func:`train`,
:func:`run_evaluation`, :class:`DepthCompleter`.

``trainer.train`` is the training *function* (``trainer.train.train``), also after the module
``trainer.train`` has been imported: the package does not let the import system rebind the name to
the module. Import names from the module with ``from trainer.train import TrainConfig`` as usual.
"""

import sys
import types

from frameio.lazy import lazy_exports

_API = {
    "build_model": "trainer.models.registry",
    "prepare_depth": "trainer.preprocess",
    "depth_completion_loss": "trainer.losses",
    "train": "trainer.train",
    "run_evaluation": "trainer.evaluate",
    "DepthCompleter": "trainer.infer",
}
lazy_exports(globals(), _API)


class _Package(types.ModuleType):
    """Keeps an API function whose name equals a submodule's (``train``): after loading
    ``trainer.train`` the import system sets the package attribute to the module; ignore that."""

    def __setattr__(self, name: str, value) -> None:
        if name in _API and isinstance(value, types.ModuleType) and value.__name__ == _API[name]:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
