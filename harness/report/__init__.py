"""HTML reports: shared helpers, the sweep page and the paper page."""
