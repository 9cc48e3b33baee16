"""MCAP recording and Rerun views of finger_tap runs (the edges of the package)."""
