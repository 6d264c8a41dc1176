"""Signed messages (bearing_as_agent.signing, .keystore; bringup --auth): what verifies and what is rejected,
by reason; the keystore's files and its one-line errors (python -m bearing_as_sim.keys, the bringup)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("nacl")

from bearing_as_agent import keystore, ros_cdr  # noqa: E402
from bearing_as_agent.distributed.messages import WINDOW_STEPS  # noqa: E402
from bearing_as_agent.signing import (REPLAY_WINDOW, TRAILER_BYTES, Auth, Signer, split,  # noqa: E402
                                      trailer_fields)
from bearing_as_sim.cli import bringup  # noqa: E402
from bearing_as_sim.cli import keys as keys_cli  # noqa: E402
from bearing_as_sim.cli.common import CliError  # noqa: E402

N = 3
TOPIC = "/drone_1/bearings"
RUN = bytes(range(16))


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("ks") / "keys"
    keystore.create(str(path), N)
    return str(path)


def auth_of(store, *own, run=RUN):
    return Auth(keystore.load(store, N, own), keystore.identities(N), run)


def bearings(step=4):
    return ros_cdr.encode_bearings(0, 40_000_000, "world", 1, step, [0, 2], [1.0, 0, 0, 0, 1.0, 0], [1.0, 1.0])


def window(current=4):
    return lambda step: 0 <= step <= current + WINDOW_STEPS


def test_a_signed_message_verifies_once_and_reads_as_the_plain_one(store):
    sim, drone1 = auth_of(store, "sim"), auth_of(store, "drone_1")
    body = bearings()
    buf = sim.signers["sim"].sign(TOPIC, body, 4)
    assert len(buf) == len(body) + TRAILER_BYTES and split(buf) == body and split(body) == body
    assert trailer_fields(buf) == (sim.owner("sim"), 4, 0, 1)
    assert ros_cdr.DECODERS["Bearings"](buf).step == 4      # the decoders ignore the trailer
    check = drone1.verifier.check
    assert check(TOPIC, drone1.owner("sim"), buf, window()) == (None, body)
    assert check(TOPIC, drone1.owner("sim"), buf, window()) == ("replayed", None)
    assert drone1.verifier.accepted == {TOPIC: 1}


@pytest.mark.parametrize("attack, reason", [
    ("unsigned", "bad_signature"), ("altered", "bad_signature"), ("other_topic", "bad_signature"),
    ("other_run", "bad_signature"), ("own_key_as_owner", "bad_signature"), ("other_participant", "unknown_key"),
    ("no_such_participant", "unknown_key"), ("future_step", "out_of_window")])
def test_every_forgery_is_rejected_by_reason(store, attack, reason):
    import nacl.signing

    sim, d2, rx = auth_of(store, "sim"), auth_of(store, "drone_2"), auth_of(store, "drone_0")
    body = bearings()
    owner = rx.owner("sim")
    buf = {
        "unsigned": lambda: body,
        "altered": lambda: sim.signers["sim"].sign(TOPIC, body, 4)[:40] + b"\x01"
                           + sim.signers["sim"].sign(TOPIC, body, 4)[41:],
        "other_topic": lambda: sim.signers["sim"].sign("/drone_2/bearings", body, 4),
        "other_run": lambda: Signer(sim.signers["sim"].key, owner, b"another run").sign(TOPIC, body, 4),
        "own_key_as_owner": lambda: Signer(nacl.signing.SigningKey.generate(), owner, RUN).sign(TOPIC, body, 4),
        # drone 2's real key cannot speak for the simulator
        "other_participant": lambda: d2.signers["drone_2"].sign(TOPIC, body, 4),
        "no_such_participant": lambda: Signer(nacl.signing.SigningKey.generate(), 99, RUN).sign(TOPIC, body, 4),
        "future_step": lambda: sim.signers["sim"].sign(TOPIC, bearings(2 ** 62), 2 ** 62),
    }[attack]()
    assert rx.verifier.check(TOPIC, owner, buf, window()) == (reason, None)
    assert rx.verifier.accepted == {}


def test_a_replay_that_overtakes_the_real_messages_takes_nothing_from_them(store):
    sim, rx = auth_of(store, "sim"), auth_of(store, "drone_1")
    owner = rx.owner("sim")
    bufs = [sim.signers["sim"].sign(TOPIC, bearings(k), k) for k in range(REPLAY_WINDOW + 2)]
    check = rx.verifier.check
    assert check(TOPIC, owner, bufs[3], window(3))[0] is None      # a copy of #3 arrives before #0..#2
    assert [check(TOPIC, owner, b, window(3))[0] for b in bufs[:4]] == [None, None, None, "replayed"]
    for k in range(4, REPLAY_WINDOW + 2):
        assert check(TOPIC, owner, bufs[k], window(k))[0] is None
    assert check(TOPIC, owner, bufs[0], window(REPLAY_WINDOW + 2))[0] == "replayed"   # too old


@pytest.mark.parametrize("seed", range(5))
def test_each_message_is_accepted_once_in_any_arrival_order(store, seed):
    """A receiver gets every real message of a topic and copies of them (the replay of a captured message: of
    an earlier step, round or the same one) in a random order, each copy before or after its original and
    after or before the ones around it: each message is accepted exactly once, the first time it arrives, and
    every other arrival is `replayed`."""
    import numpy as np

    rng = np.random.default_rng(seed)
    sim, rx = auth_of(store, "sim"), auth_of(store, "drone_1")
    owner = rx.owner("sim")
    bufs = [sim.signers["sim"].sign(TOPIC, bearings(k // 2), k // 2, k % 2) for k in range(40)]
    copies = [int(k) for k in rng.integers(len(bufs), size=60)]
    arrivals = [int(k) for k in rng.permutation(len(bufs) + len(copies))]   # k >= len(bufs): a copy
    order = [k if k < len(bufs) else copies[k - len(bufs)] for k in arrivals]
    assert any(order.index(k) < k and order.count(k) > 1 for k in range(len(bufs)))   # a copy overtakes
    got = [rx.verifier.check(TOPIC, owner, bufs[k], window(19))[0] for k in order]
    first = {}
    for pos, k in enumerate(order):
        first.setdefault(k, pos)
    assert got == [None if first[k] == pos else "replayed" for pos, k in enumerate(order)]
    assert rx.verifier.accepted == {TOPIC: len(bufs)}


def test_a_copy_that_overtakes_63_messages_takes_nothing_from_them(store):
    """The window is REPLAY_WINDOW messages wide: a copy of the newest that overtakes the 63 before it (no
    receiver ever lags so far behind a topic it still needs in lockstep: a sender runs at most two rounds
    ahead of its neighbours) leaves each of those to be accepted once; older than the window is `replayed`."""
    sim, rx = auth_of(store, "sim"), auth_of(store, "drone_1")
    owner = rx.owner("sim")
    bufs = [sim.signers["sim"].sign(TOPIC, bearings(k), k) for k in range(REPLAY_WINDOW + 1)]
    check = rx.verifier.check
    assert check(TOPIC, owner, bufs[REPLAY_WINDOW - 1], window(99))[0] is None
    assert [check(TOPIC, owner, b, window(99))[0] for b in bufs[:REPLAY_WINDOW - 1]] == [None] * (REPLAY_WINDOW - 1)
    assert check(TOPIC, owner, bufs[REPLAY_WINDOW], window(99))[0] is None     # seq 65: seq 1 leaves the window
    assert [check(TOPIC, owner, b, window(99))[0] for b in bufs] == ["replayed"] * (REPLAY_WINDOW + 1)
    assert rx.verifier.accepted == {TOPIC: REPLAY_WINDOW + 1}


def test_a_keystore_gives_a_process_its_own_key_only(store):
    keys = keystore.load(store, N, ["drone_1"])
    assert list(keys.own) == ["drone_1"] and sorted(keys.public) == sorted(keystore.identities(N))
    for ident in keystore.identities(N):
        assert os.stat(keystore.key_path(store, ident)).st_mode & 0o777 == 0o600


def _copy(store, tmp_path):
    import shutil

    dst = tmp_path / "copy"
    shutil.copytree(store, dst)
    return str(dst)


@pytest.mark.parametrize("damage, message", [
    ("missing", "no such directory"),
    ("unreadable", "cannot read public.json"),
    ("others_can_read", "accessible by others"),
    ("other_n", "made for n = 3"),
    ("other_ids", "made for n = 3"),
    ("corrupt_key", "is corrupt"),
    ("other_key", "does not match"),
    ("not_json", "not JSON"),
])
def test_a_bad_keystore_is_one_line_and_exit_2(store, tmp_path, damage, message, capsys):
    path = _copy(store, tmp_path)
    n = N
    pub = os.path.join(path, keystore.PUBLIC)
    if damage == "missing":
        path = str(tmp_path / "nowhere")
    elif damage == "unreadable":          # (as root, a mode does not stop a read: a directory does)
        os.remove(pub)
        os.mkdir(pub)
    elif damage == "others_can_read":
        os.chmod(keystore.key_path(path, "drone_1"), 0o644)
    elif damage == "other_n":
        n = 4
    elif damage == "other_ids":
        doc = json.load(open(pub))
        doc["public_keys"]["drone_7"] = doc["public_keys"].pop("drone_2")
        json.dump(doc, open(pub, "w"))
    elif damage == "corrupt_key":
        with open(keystore.key_path(path, "sim"), "w") as fh:
            fh.write("not a key\n")
    elif damage == "other_key":
        with open(keystore.key_path(path, "sim"), "w") as fh:
            fh.write("00" * 32 + "\n")
    else:
        with open(pub, "w") as fh:
            fh.write("{")
    with pytest.raises(CliError, match=message):
        bringup.parse_args(["--n", str(n), "--auth", "--keystore", path, "--out", str(tmp_path / "o")])
    assert keys_cli.main(["check", path, "--n", str(n)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err


def test_the_bringup_refuses_auth_it_cannot_honour(tmp_path):
    with pytest.raises(CliError, match="--keystore needs --auth"):
        bringup.parse_args(["--keystore", str(tmp_path), "--out", str(tmp_path / "o")])
    with pytest.raises(CliError, match="needs --transport dds"):
        bringup.parse_args(["--auth", "--transport", "inproc", "--out", str(tmp_path / "o")])


def test_auth_reaches_every_node_and_a_fresh_keystore_is_made_for_the_run(tmp_path):
    path, _ = bringup.launch_plan(["--n", "4", "--auth", "--out", str(tmp_path)], "python3")
    import yaml

    shared = yaml.safe_load(open(path))["/**"]["ros__parameters"]
    assert shared["auth"] is True and len(bytes.fromhex(shared["auth_run"])) == 16
    keystore.load(shared["auth_keystore"], 4, keystore.identities(4))
    assert shared["auth_keystore"] == str(tmp_path / "keys")
    plain, _ = bringup.launch_plan(["--n", "4", "--out", str(tmp_path / "plain")], "python3")
    assert "auth" not in yaml.safe_load(open(plain))["/**"]["ros__parameters"]


def test_keys_create_refuses_a_used_directory(tmp_path):
    (tmp_path / "x").write_text("")
    out = subprocess.run([sys.executable, "-m", "bearing_as_sim.keys", "create", str(tmp_path), "--n", "2"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "not an empty directory" in out.stderr
    assert "Traceback" not in out.stderr
