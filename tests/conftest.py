"""Suite-wide settings: property tests draw the same examples on every run.

Hypothesis otherwise draws fresh random examples each run (and a clean CI clone has no
example database), so a rare falsifying example could pass locally and fail CI, or the
reverse: a test must not depend on that luck.  ``HYPOTHESIS_PROFILE=explore`` draws
fresh examples for a search by hand (``pytest --hypothesis-seed`` picks a seed).
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
