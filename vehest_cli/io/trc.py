"""PEAK PCAN ``.trc`` reader: python-can's ``TRCReader`` parses every version it knows (1.0,
1.1, 1.3, 2.0, 2.1), batches become columnar (``textlog.py``).

python-can gives absolute float seconds (from ``$STARTTIME`` or the header's start time; a
version 1.0 file has only offsets since the start of the recording) and the 1-based bus
number as the channel.  Float seconds of an epoch time keep about 0.2 us: python-can's own
resolution for this format.
"""

from __future__ import annotations

import logging

from .textlog import TextLogReader


class TrcReader(TextLogReader):
    format = "trc"
    suffixes = (".trc",)

    @staticmethod
    def sniff(head: bytes) -> bool:
        text = head.lstrip(b"\xef\xbb\xbf").lstrip()
        return text.startswith((b";$FILEVERSION", b";##########", b";   Start time", b";\r\n", b";\n"))

    def _messages(self, text):
        import can

        logging.getLogger("can.io.trc").setLevel(logging.ERROR)
        return can.TRCReader(text)
