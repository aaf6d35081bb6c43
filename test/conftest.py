"""Test-wide settings: property tests are deterministic (same examples every run) and untimed."""

from hypothesis import settings

# Derandomized so CI and every developer see the same examples; no deadline, because a loaded
# 2-core machine makes per-example timing meaningless (speed lives in bench/, not in tests).
settings.register_profile("omni_base", derandomize=True, deadline=None)
settings.load_profile("omni_base")
