"""PPO (Schulman et al.): `agent.make_agent`, `losses` (clipped surrogate, GAE), the `ppo.*` section (`config`)."""
