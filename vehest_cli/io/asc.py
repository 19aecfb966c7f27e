"""Vector ASC reader: python-can's ``ASCReader`` parses the text, batches become columnar
(``textlog.py``: the bounded text stream, skipped lines, cut last lines).

ASC is text, rarely the bulk of a fleet's data, and its dialects (locales, CANoe versions,
missing ``Begin Triggerblock``) are what python-can's parser already handles, so it is
used as is.  ``.asc.gz`` is read through ``gzip``.  Timestamps: python-can gives float
seconds relative to the ``date`` line; vehest adds that absolute start (milliseconds in the
header) as int64 ns, so long logs keep their microseconds.
"""

from __future__ import annotations

import logging

from .textlog import TextLogReader


class AscReader(TextLogReader):
    format = "asc"
    suffixes = (".asc", ".asc.gz")

    @staticmethod
    def sniff(head: bytes) -> bool:
        if head.startswith(b"\x1f\x8b"):
            return True  # gzip: only .asc.gz is supported
        text = head.lstrip(b"\xef\xbb\xbf").lstrip()
        return text[:4].lower() in (b"date", b"base", b"begi", b"// v", b"inte", b"no i") or text[:2] == b"//"

    def _messages(self, text):
        import can

        logging.getLogger("can.io.asc").setLevel(logging.ERROR)
        return can.ASCReader(text)  # relative seconds: small floats keep microseconds exactly

    def _start_ns(self, reader) -> int:
        """Absolute start from the ASC ``date`` line (millisecond resolution), 0 when absent."""
        date = getattr(reader, "date", None)
        if not date:
            return 0
        try:
            return int(round(reader._datetime_to_timestamp(date) * 1000)) * 1_000_000
        except Exception:  # python-can raises on dates it cannot parse
            return 0

    def _bus(self, channel) -> int:
        return channel + 1 if isinstance(channel, int) else 1  # python-can's ASC channels are 0-based

    def _finish(self, text) -> None:
        if text.began and not text.ended and not self.report.truncated:
            self.report.truncated = True
            self.report.warnings.append(f"{self.path.name}: no 'End TriggerBlock' after line {text.lineno}: the "
                                        "file ends early (cut while writing?); the frames before it were kept")
