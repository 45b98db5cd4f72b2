"""What the end-to-end tests share, one module per topic:

- `dialect`: MAVLink 2 for pymavlink (the one place that sets it), the
  ardupilotmega dialect, and the fleet dialect made by pymavlink's mavgen;
- `binaries`: where the built binaries and MAVProxy are;
- `procs`: free ports, a process with its log and its stop, MAVProxy and
  `mission` runs;
- `sitl`: `sitl run` with ports and a state directory of its own;
- `bridge`: `gcs-bridge` between given endpoints;
- `gcs`: a pymavlink ground station: its heartbeat, waiting for a boat's
  messages, commands, parameters, STATUSTEXT;
- `mission`: the mission protocol from the ground station's side;
- `aio`: MAVSDK's asyncio API, run with its cleanup;
- `browser`: a survey report's page in headless chromium.

Fixtures are in tests/conftest.py; tests import from here, never from it.
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the repository
