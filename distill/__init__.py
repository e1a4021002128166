"""distill: teachers → proxy labels (HDF5 shards + Parquet manifests) → DWARF student → KITTI metrics."""

__version__ = "0.1.0"
