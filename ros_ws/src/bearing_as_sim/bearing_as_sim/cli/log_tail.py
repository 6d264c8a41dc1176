"""Following a growing log file line by line (the bringup relays the simulator's log as it is written)."""
from __future__ import annotations


class LogTail:
    """New complete lines of a growing log file (a partial last line waits for its newline)."""

    def __init__(self, path: str):
        self.path, self.pos, self.buf = path, 0, b""

    def lines(self) -> list[str]:
        try:
            with open(self.path, "rb") as fh:
                fh.seek(self.pos)
                data = fh.read()
                self.pos = fh.tell()
        except OSError:
            return []
        self.buf += data
        *done, self.buf = self.buf.split(b"\n")
        return [d.decode(errors="replace") for d in done]
