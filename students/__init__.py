"""students: DWARF, its layers, losses, devkit metrics, data and training. Imports manifests only."""
