"""Position and attitude controllers of An, Zhou & Wang (2024) and the baselines."""
