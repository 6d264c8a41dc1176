"""Signed messages (bringup --auth): every message an agent or the simulator acts on carries an Ed25519
signature over its serialized content, its topic, its sender, its step and round, a per-topic sequence
number and the run's id; a receiver rejects, and counts by reason, what does not verify.

Where the signature goes: after the serialized (CDR) message, as a fixed-size trailer

  CDR body | signer u32 | step u64 | round u32 | seq u64 | signature (64 bytes) | MAGIC     (little endian)

DDS carries a serialized payload byte for byte, and CDR readers (rclpy's and ros_cdr's decoders) read the
fields they know and ignore what follows, so the message types stay as they are: the custom messages need no
new field (no other code changes its layout), and the standard ones (nav_msgs/Odometry, geometry_msgs
TwistStamped), which cannot get a field, keep their type and their consumers, without a second topic per
message. `split` gives back the body (the recorder stores that: rosbag2 readers check the CDR size).

What a receiver checks, in this order (the cheap checks first, so that junk costs no signature check):
  bad_signature  no trailer
  unknown_key    the signer is not the participant that owns the topic (a key holder cannot sign for another:
                 drone k's key on /drone_j/state), or no such participant
  out_of_window  the signed step is past the receiver's window (distributed.messages.WINDOW_STEPS)
  bad_signature  the signature does not verify with the owner's public key (forged, wrong key, altered)
  replayed       a valid signature whose sequence number was accepted before on that topic, or is more than
                 REPLAY_WINDOW behind the newest (a captured real message sent again, of an earlier step or
                 round or the same one); a window rather than "newer than the last" so that a replayed copy
                 that overtakes the real messages before it does not make those look like replays
The signed bytes start with the run's id (`auth_run`, fresh for every bringup), so that a message captured in
another run with the same keystore does not verify either.
"""
from __future__ import annotations

import struct

MAGIC = b"BAS1"
_FIELDS = struct.Struct("<IQIQ")          # signer index, step, round, seq
SIG_BYTES = 64
TRAILER_BYTES = _FIELDS.size + SIG_BYTES + len(MAGIC)
_DOMAIN = b"bearing-as signed message 1\0"
REASONS = ("bad_signature", "unknown_key", "out_of_window", "replayed")
REPLAY_WINDOW = 64


def _context(run: bytes, topic: str) -> bytes:
    return _DOMAIN + run + b"\0" + topic.encode() + b"\0"


def split(buf: bytes) -> bytes:
    """The CDR body of a message, without its trailer if it has one."""
    return buf[:-TRAILER_BYTES] if len(buf) > TRAILER_BYTES and buf[-len(MAGIC):] == MAGIC else buf


def trailer_fields(buf: bytes) -> tuple:
    """(signer, step, round, seq) of a signed message (for tools and tests)."""
    return _FIELDS.unpack_from(buf, len(buf) - TRAILER_BYTES)


class Signer:
    """One participant's signing key: `sign(topic, body, step, round)` -> body + trailer."""

    def __init__(self, key, index: int, run: bytes = b""):
        self.key, self.index, self.run = key, int(index), bytes(run)
        self.seq: dict[str, int] = {}
        self._ctx: dict[str, bytes] = {}

    def sign(self, topic: str, body: bytes, step: int, rnd: int = 0) -> bytes:
        seq = self.seq.get(topic, 0) + 1
        self.seq[topic] = seq
        ctx = self._ctx.get(topic)
        if ctx is None:
            ctx = self._ctx[topic] = _context(self.run, topic)
        fields = _FIELDS.pack(self.index, int(step), int(rnd), seq)
        return body + fields + self.key.sign(ctx + body + fields).signature + MAGIC


class Verifier:
    """Every participant's public key (by index: identities(n)) and the last sequence number accepted per
    topic. `check(topic, owner, buf, in_window)` -> (None, body) or (reason, None)."""

    def __init__(self, public_keys, run: bytes = b""):
        from nacl.exceptions import BadSignatureError

        self.keys = list(public_keys)
        self.run = bytes(run)
        self.seen: dict[str, tuple] = {}        # topic -> (newest seq, bit k set: seq newest - k accepted)
        self.accepted: dict[str, int] = {}      # messages that verified, by topic (for the audit)
        self._ctx: dict[str, bytes] = {}
        self._bad = BadSignatureError

    def check(self, topic: str, owner: int, buf: bytes, in_window) -> tuple:
        n = len(buf)
        if n <= TRAILER_BYTES or buf[-len(MAGIC):] != MAGIC:
            return "bad_signature", None
        end = n - TRAILER_BYTES
        signer, step, _rnd, seq = _FIELDS.unpack_from(buf, end)
        if signer != owner or not 0 <= signer < len(self.keys):
            return "unknown_key", None
        if not in_window(step):
            return "out_of_window", None
        ctx = self._ctx.get(topic)
        if ctx is None:
            ctx = self._ctx[topic] = _context(self.run, topic)
        sig_at = end + _FIELDS.size
        body = buf[:end]
        try:
            self.keys[signer].verify(ctx + buf[:sig_at], buf[sig_at:sig_at + SIG_BYTES])
        except self._bad:
            return "bad_signature", None
        newest, mask = self.seen.get(topic, (0, 1))
        if seq > newest:
            mask = ((mask << (seq - newest)) | 1) & ((1 << REPLAY_WINDOW) - 1)
            newest = seq
        else:
            bit = 1 << (newest - seq)
            if newest - seq >= REPLAY_WINDOW or mask & bit:
                return "replayed", None
            mask |= bit
        self.seen[topic] = (newest, mask)
        self.accepted[topic] = self.accepted.get(topic, 0) + 1
        return None, body


class Auth:
    """What one process signs and checks with: a Signer per participant it runs, one Verifier."""

    def __init__(self, keys, order, run: bytes = b""):
        """keys: a keystore.Keys; order: every identity of the run (keystore.identities(n)), whose position
        is the signer index of the trailer."""
        self.index = {ident: k for k, ident in enumerate(order)}
        self.signers = {ident: Signer(key, self.index[ident], run) for ident, key in keys.own.items()}
        self.verifier = Verifier([keys.public[ident] for ident in order], run)

    def owner(self, identity: str) -> int:
        return self.index[identity]
