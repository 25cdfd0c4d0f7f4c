"""A toy on-policy algorithm (one-step actor-critic) that lives outside the package: the test that adds it with one
registry line (`registry.registered`) shows that an on-policy algorithm needs no PPO part and no trainer edit."""
