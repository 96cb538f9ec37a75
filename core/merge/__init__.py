"""collabslam.merge.pair: map merging (Carpin's Hough spectrum) and its evaluation."""
