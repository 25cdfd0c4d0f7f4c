"""MinRed on SAC: `agent.make_agent` (its bonus losses are in `agents.bonus`), the `minred.*` section in `config`."""
