"""SAC (Haarnoja et al. 2018): `agent.make_agent`, the pure losses in `losses`, the `sac.*` section in `config`."""
