"""Stability and synchronization analysis: periodic orbits modulo the rotation symmetry and
their Floquet multipliers, continuation (:mod:`.floquet`), basins of attraction
(:mod:`.basins`), phase measures (:mod:`.phase`), Lyapunov exponents (:mod:`.lyapunov`)."""
