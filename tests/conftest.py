"""Suite-wide settings.

Commands whose `--rerun` default is `spawn` on a desktop would open viewer windows from the tests;
CI=1 makes the default `off` everywhere (tests of the default itself pass their own environment).
"""

import os

os.environ.setdefault("CI", "1")
