"""Files: atomic writes, EXR, the dataset layout and the render cache."""
