"""Keep python-can from importing asammdf (0.8-1 s) at ``import can``.

python-can's ``can.io.mf4`` imports asammdf at module level whenever it is installed, and
``import can`` (which cantools does) imports ``can.io.mf4``: with asammdf installed for
vehest's own MF4 reader, every command that decodes a DBC paid about a second more at start
(``vehest info`` 0.4 s -> 1.4 s).  vehest reads MF4 with asammdf directly (``io/mf4.py``) and
never uses python-can's MF4 classes, so this finder refuses asammdf to that one module only:
python-can then sets its MF4 support aside, as it does when asammdf is absent, and asammdf
imports normally everywhere else (vehest's reader, a user's notebook).  Effect: in a process
that imported vehest before python-can, ``can.MF4Reader`` is unavailable; use asammdf.
"""

from __future__ import annotations

import sys


class HideAsammdfFromPythonCan:
    """A meta path finder (``find_spec`` is the whole protocol; not derived from
    ``importlib.abc.MetaPathFinder``, whose import pulls in importlib.resources, tempfile and
    shutil: 20 ms of every command's start)."""

    def find_spec(self, name, path=None, target=None):
        if name != "asammdf":
            return None
        frame = sys._getframe(1)
        while frame is not None:
            if frame.f_globals.get("__name__") == "can.io.mf4":
                raise ImportError("asammdf is not imported for python-can's MF4 support (vehest_cli/_startup.py)")
            frame = frame.f_back
        return None


def install() -> None:
    if "can.io.mf4" not in sys.modules and not any(isinstance(f, HideAsammdfFromPythonCan) for f in sys.meta_path):
        sys.meta_path.insert(0, HideAsammdfFromPythonCan())
