"""The paper's image-space dToF simulator (section 3.5): sensor families, noise augmentations and
a composable pipeline. numpy/OpenCV only.

Every step and pipeline is callable as ``step(z_depth, K, rng) -> sparse``: ``z_depth`` HxW
metres (0, NaN, inf = invalid), ``K`` 3x3 pixels, ``rng`` a ``numpy.random.Generator``; returns
HxW float32 z-depth metres, 0 = no measurement.
"""

from sensors.imagespace._common import GroundTruth, clean_depth, depth_edges
from sensors.imagespace.flash import RandomPoints, sample_points
from sensors.imagespace.masks import EdgeHoles, PerlinHoles, SquareHoles, edge_mask, perlin_mask, square_mask
from sensors.imagespace.morphology import BoundaryDegradation, morph_boundaries
from sensors.imagespace.noise import GaussianNoise, Outliers, SpatialJitter, inject_outliers, jitter_points
from sensors.imagespace.perlin import perlin_noise
from sensors.imagespace.presets import PIPELINE_PRESETS, get_pipeline
from sensors.imagespace.rotating import (
    PAPER_ROTATING,
    VELODYNE_ROTATING,
    RotatingConfig,
    RotatingScan,
    ScanParams,
    ScanPoints,
)
from sensors.imagespace.steps import Identity, Maybe, OneOf, Pipeline, Step, chain
from sensors.imagespace.subvga import SubVGA

__all__ = [
    "PAPER_ROTATING",
    "PIPELINE_PRESETS",
    "VELODYNE_ROTATING",
    "BoundaryDegradation",
    "EdgeHoles",
    "GaussianNoise",
    "GroundTruth",
    "Identity",
    "Maybe",
    "OneOf",
    "Outliers",
    "PerlinHoles",
    "Pipeline",
    "RandomPoints",
    "RotatingConfig",
    "RotatingScan",
    "ScanParams",
    "ScanPoints",
    "SpatialJitter",
    "SquareHoles",
    "Step",
    "SubVGA",
    "chain",
    "clean_depth",
    "depth_edges",
    "edge_mask",
    "get_pipeline",
    "inject_outliers",
    "jitter_points",
    "morph_boundaries",
    "perlin_mask",
    "perlin_noise",
    "sample_points",
    "square_mask",
]
