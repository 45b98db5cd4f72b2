"""What the end-to-end tests share, one module per topic:

- `dialect`: MAVLink 2 for pymavlink (the one place that sets it), the
  ardupilotmega dialect, and the fleet dialect made by pymavlink's mavgen.

Fixtures are in tests/conftest.py; tests import from here, never from it.
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the repository
