"""The paper's Figures 3, 4 and 5 as commands: `python -m experiments.paper {fig3,fig4,fig5} ...` (see __main__)."""
