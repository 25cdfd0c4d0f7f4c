"""Analysis of finished runs: statistics over seeds (rliable), plots, and the toy rectified-Gaussian MDP (paper 4.1)."""
