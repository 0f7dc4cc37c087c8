"""The world the controllers act on: quadrotor dynamics and reference trajectories."""
