"""Reports: the standalone interactive HTML report (``html``, ``interactive``, ``page``; the campaign's page in
``campaign_page``), the paper's figure panels per platform (Matplotlib PNGs beside it), run logs (MCAP, NPZ)."""
