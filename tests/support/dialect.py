"""MAVLink 2 for every pymavlink connection of the tests, and the dialects.

pymavlink picks its wire protocol when `mavutil` is first imported, from
the MAVLINK20 environment variable: this module sets it before that
import, so a module takes `mavutil` and the dialects from here
(conftest.py imports it before any test module is collected).

`load_fleet_dialect` makes dialect/message_definitions/fleet.xml (which
includes ardupilotmega.xml) a pymavlink module with pymavlink's own
mavgen, so that a test reads FLEET_* messages as a user's script would;
`speak` makes a connection parse and send its messages.
"""
import importlib.util
import os
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v10 import ardupilotmega as mav1  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

from support import ROOT  # noqa: E402

__all__ = ["mavutil", "mav1", "mav2", "load_fleet_dialect", "speak"]

FLEET_XML = ROOT / "dialect" / "message_definitions" / "fleet.xml"


def load_fleet_dialect(out_dir: Path):
    """The fleet dialect as a module, generated into `out_dir`."""
    from pymavlink.generator import mavgen

    out = out_dir / "fleet.py"
    opts = mavgen.Opts(output=str(out), wire_protocol="2.0", language="Python3", validate=False)
    assert mavgen.mavgen(opts, [str(FLEET_XML)])
    spec = importlib.util.spec_from_file_location("fleet_dialect", out)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def speak(conn, dialect):
    """Makes a pymavlink connection parse and send `dialect`'s messages."""
    old = conn.mav
    conn.mav = dialect.MAVLink(conn, srcSystem=old.srcSystem, srcComponent=old.srcComponent)
    conn.mav.robust_parsing = old.robust_parsing
    return conn
