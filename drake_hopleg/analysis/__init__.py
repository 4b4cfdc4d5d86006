"""Analysis that needs no simulation: closed-form impact transmissibility (the paper's Sec. III).

Modules:
    transmissibility: T(s) = (b s + k) / (m s^2 + b s + k), its Bode data, peak, crossover and the
        reaction time a phase lag buys the controller.
    bode_plots: tables, CSV/JSON/Markdown writers and Bode figures for sweeps (Figs. 3 and 4).

This package does not import Drake.
"""
