"""NovelD on SAC: `agent.make_agent` (its bonus losses are in `agents.bonus`), the `noveld.*` section in `config`."""
