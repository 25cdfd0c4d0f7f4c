"""TD3 (Fujimoto et al. 2018): `agent.make_agent`, `losses`, the `td3.*` section in `config`."""
