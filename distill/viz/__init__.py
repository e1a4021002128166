"""Pictures: flow and disparity colour maps, error maps, sample panels; the charts (Table 2 bars, learning curves,
GT scarcity) drawn with matplotlib."""
