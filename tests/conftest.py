import os
import sys
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # before any pymavlink import (MAVLink 2 framing)
os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config"
sys.path.insert(0, str(ROOT))
