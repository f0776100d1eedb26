"""Recorded flights in the EuRoC/ASL folder format, readable by other people's SLAM systems."""

from monoexplore.dataset.euroc import EurocDataset, EurocWriter

__all__ = ["EurocDataset", "EurocWriter"]
