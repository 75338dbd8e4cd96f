"""Make the localize test helpers (datasets, synthetic) importable."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
