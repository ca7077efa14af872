"""Learning environments on the runner's own closed loop: dm_control and Gymnasium."""
