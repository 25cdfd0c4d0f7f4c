"""MNSE (the paper): SAC on an inner action e and a learned bijection a = f_theta(e).

`action_map` (the piecewise-linear map), `inverse_dynamics` (p_inv(e | s, s')), `forward_model` (for the pathwise
theta gradient), `losses`, `objectives` (theta's objectives by name, and p_inv's target), `agent` (`make_agent`,
`step_metrics`) and the `mnse.*` section in `config`; docs/mnse.md.
"""
