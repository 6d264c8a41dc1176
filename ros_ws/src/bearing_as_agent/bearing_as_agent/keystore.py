"""The run's signing keys (bringup --auth): one Ed25519 key pair per participant -- the simulator (`sim`) and
each drone (`drone_<i>`) -- in a keystore directory (docs/ros.md, "Authenticated messages"):

  DIR/public.json        {"format": FORMAT, "n": N, "public_keys": {identity: hex}}: every participant's
                         public key, the only file every host needs
  DIR/private/<id>.key   one participant's 32-byte secret seed (hex, one line), mode 0600: only the host that
                         runs that participant needs it

`create(dir, n)` writes a fresh keystore; `load(dir, n, identities)` gives a process its own signing keys and
every public key, and nothing else. Every problem is a KeystoreError with one line: a missing or unreadable
keystore, a key file that others can read, a keystore made for another N or other identities, a corrupt key.
"""
from __future__ import annotations

import json
import os
import stat
from dataclasses import dataclass

FORMAT = "bearing-as keystore 1"
SIM = "sim"
PUBLIC = "public.json"
PRIVATE = "private"


class KeystoreError(ValueError):
    """A keystore that cannot be used (one line)."""


def drone(i: int) -> str:
    return f"drone_{int(i)}"


def identities(n: int) -> list[str]:
    """Every participant of a run of n drones: the simulator, then the drones by id."""
    return [SIM] + [drone(i) for i in range(int(n))]


def _nacl():
    try:
        import nacl.signing
    except ImportError:  # pragma: no cover - PyNaCl is in requirements.txt and package.xml
        raise KeystoreError("--auth needs PyNaCl (pip install PyNaCl; apt: python3-nacl)") from None
    return nacl.signing


def key_path(path: str, identity: str) -> str:
    return os.path.join(path, PRIVATE, f"{identity}.key")


def create(path: str, n: int) -> str:
    """A fresh keystore for n drones in `path` (new or empty); returns the path of public.json."""
    if n < 1:
        raise KeystoreError(f"a keystore needs n >= 1 drones, got {n}")
    if os.path.exists(path) and (not os.path.isdir(path) or os.listdir(path)):
        raise KeystoreError(f"keystore {path} exists and is not an empty directory")
    signing = _nacl()
    os.makedirs(os.path.join(path, PRIVATE), mode=0o700, exist_ok=True)
    public = {}
    for ident in identities(n):
        key = signing.SigningKey.generate()
        # O_EXCL + mode 0600 at creation: the secret is never readable by others, not even for a moment
        fd = os.open(key_path(path, ident), os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as fh:
            fh.write(bytes(key).hex() + "\n")
        public[ident] = bytes(key.verify_key).hex()
    out = os.path.join(path, PUBLIC)
    with open(out, "w", encoding="utf-8") as fh:
        json.dump({"format": FORMAT, "n": int(n), "public_keys": public}, fh, indent=1)
    return out


@dataclass(frozen=True)
class Keys:
    """What one process holds: its own signing keys by identity, and every participant's public key."""
    own: dict            # identity -> nacl SigningKey
    public: dict         # identity -> nacl VerifyKey


def read_public(path: str, n: int) -> dict:
    """{identity: VerifyKey} of the keystore in `path`, checked to be made for a run of n drones."""
    signing = _nacl()
    file = os.path.join(path, PUBLIC)
    if not os.path.isdir(path):
        raise KeystoreError(f"keystore {path}: no such directory")
    try:
        with open(file, encoding="utf-8") as fh:
            doc = json.load(fh)
    except OSError as exc:
        raise KeystoreError(f"keystore {path}: cannot read {PUBLIC} ({exc.strerror or exc})") from None
    except ValueError:
        raise KeystoreError(f"keystore {path}: {PUBLIC} is not JSON") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(doc.get("public_keys"), dict):
        raise KeystoreError(f"keystore {path}: {PUBLIC} is not a {FORMAT!r} file")
    keys = doc["public_keys"]
    if doc.get("n") != n or sorted(keys) != sorted(identities(n)):
        raise KeystoreError(f"keystore {path} was made for n = {doc.get('n')} (identities "
                            f"{', '.join(sorted(keys))}), this run has n = {n}")
    out = {}
    for ident, hexkey in keys.items():
        try:
            out[ident] = signing.VerifyKey(bytes.fromhex(hexkey))
        except (TypeError, ValueError, Exception) as exc:  # noqa: BLE001 - nacl raises its own ValueError kinds
            raise KeystoreError(f"keystore {path}: corrupt public key of {ident} ({exc})") from None
    return out


def read_private(path: str, identity: str, public: dict):
    """`identity`'s SigningKey from the keystore in `path`: the file must be private (no group or other
    permission bits) and hold the seed of the public key in public.json."""
    signing = _nacl()
    file = key_path(path, identity)
    try:
        mode = os.stat(file).st_mode
    except OSError as exc:
        raise KeystoreError(f"keystore {path}: no key for {identity} ({file}: {exc.strerror})") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeystoreError(f"key file {file} is accessible by others (mode {stat.S_IMODE(mode):04o}); "
                            f"make it private: chmod 600 {file}")
    try:
        with open(file, encoding="utf-8") as fh:
            text = fh.read().strip()
    except OSError as exc:
        raise KeystoreError(f"key file {file}: cannot read it ({exc.strerror})") from None
    try:
        seed = bytes.fromhex(text)
        if len(seed) != 32:
            raise ValueError
        key = signing.SigningKey(seed)
    except ValueError:
        raise KeystoreError(f"key file {file} is corrupt (expected 64 hex digits)") from None
    if bytes(key.verify_key) != bytes(public[identity]):
        raise KeystoreError(f"key file {file} is corrupt: it does not match {identity}'s public key in "
                            f"{os.path.join(path, PUBLIC)}")
    return key


def load(path: str, n: int, own=()) -> Keys:
    """The keys of a process that runs the participants `own` (identities) in a run of n drones."""
    public = read_public(path, n)
    return Keys(own={ident: read_private(path, ident, public) for ident in own}, public=public)
