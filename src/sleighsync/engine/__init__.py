"""The engine: everything Numba compiles.

Vector fields (:mod:`.model`), their tangent-linear form (:mod:`.variational`), sin/cos
(:mod:`.trig`), vector intrinsics (:mod:`._simd`), four lanes of a quantity as one value
(:mod:`._vec`), Runge-Kutta tableaux and the one stepper
and controller (:mod:`.stepper`), and the batch engine with its Python API (:mod:`.ensemble`).
Importing this package first drops compiled kernels whose sources changed (:mod:`._jitcache`).
"""

from ._jitcache import sync_cache

sync_cache()  # before any compiled kernel of this package is loaded from disk
