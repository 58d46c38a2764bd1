"""One compilation policy for every physics kernel.

Kernels are cached on disk (the first run compiles for tens of seconds, later runs load in
under one), and use IEEE float semantics: a division by zero gives inf or NaN instead of
raising inside the loop; the twin checks its state after each call instead.
"""

from numba import njit

kernel = njit(cache=True, error_model="numpy")
inline_kernel = njit(cache=True, error_model="numpy", inline="always")
