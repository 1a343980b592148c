"""A strict test environment (like diffrax's): float64 available, implicit rank promotion raises.

Tests that check float32 behaviour pass float32 arrays explicitly.
"""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
