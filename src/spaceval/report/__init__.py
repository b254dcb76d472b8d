"""Reports: the paper's figure panels per platform, the HTML report, run logs (MCAP, NPZ)."""
