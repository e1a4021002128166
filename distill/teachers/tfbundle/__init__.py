"""TensorFlow V2 checkpoint (tensor bundle) reader and writer without TensorFlow.

Format: docs/teachers_netdef.md, tfbundle. ``read_bundle(prefix)`` / ``BundleReader`` read, ``write_bundle``
writes (used by tests to build full-size netdef checkpoints under the real names).
"""

from distill.teachers.tfbundle.bundle import BundleEntry, BundleReader, read_bundle, write_bundle

__all__ = ["BundleEntry", "BundleReader", "read_bundle", "write_bundle"]
