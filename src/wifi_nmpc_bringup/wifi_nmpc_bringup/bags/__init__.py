"""MCAP bags: reading and writing (``bagfile``), recovery, analysis."""
