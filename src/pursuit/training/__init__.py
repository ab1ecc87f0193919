"""Learning from play: the replay buffer, the training loop, checkpoints and run folders."""
