"""Pictures: flow and disparity colour maps, error maps, sample panels."""
