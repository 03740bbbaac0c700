"""Loads the labelled LiDAR training sets that `bodyscan generate` writes: a manifest and MCAP shards,
read with `mcap` and `numpy` only.

    from bodyscan_dataset import open_dataset
    ds = open_dataset("out/set", split="train")
    sample = ds[0]                 # Sample: index, points, labels, depth_image
    sample.person_points["z"]      # m, sensor frame
"""
from .dataset import (FORMAT, FORMAT_VERSION, SAMPLE_PERIOD_NS, BodyscanDataset, DatasetError, Sample,
                      open_dataset)

__version__ = "0.1.0"
__all__ = ["open_dataset", "BodyscanDataset", "Sample", "DatasetError", "FORMAT", "FORMAT_VERSION",
           "SAMPLE_PERIOD_NS", "__version__"]
