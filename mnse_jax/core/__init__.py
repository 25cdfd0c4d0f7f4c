"""Parts every algorithm shares: networks, the replay buffer, observation normalization, the gradient step, the
stored transition and `Agent` interface (`types`), and the kNN entropy estimate of the diagnostics."""
