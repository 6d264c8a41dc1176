"""The round protocol: which neighbour messages each communication round consumes, and when a round can run.
Used by the ROS agent node (over DDS) and by the in-process network (bearing_as_sim.engines.network), so that
both move the same messages to the same rounds.

Tags (messages.py). A control step t has R rounds; global round k = t R + r. Before step 0 every agent sends
its initial message, tag (0, 0) (INITIAL_TAG): the handshake of the run. Round r of step t sends (t, r + 1),
so round k consumes the tag `consumed_tag(k)`: (0, 0) for k = 0, else the tag sent in round k - 1 -- (t, r)
for r > 0 and (t - 1, R) for r = 0, t > 0. `round_index(tag)` is the inverse: the round that consumes `tag`.

`TagBuffer` keeps neighbour messages that arrived before the round that consumes them (keyed by that round's
tag, one message per sender). `Lockstep` is one drone's place in a lockstep run: round r of step t runs once
the sensor data of step t (every kind, odometry included) and every neighbour's message of the consumed tag
are here, whatever their arrival order. `Realtime` answers each step once, as soon as its sensor data is here,
with whatever neighbour messages were accepted since the previous answer (one round per step; a late input is
a missed deadline); an `optional` kind (odometry) goes with the answer only if its newest data is of the step
answered, else as None (missing: the Agent counts it, and never uses an older reading).

`current_step(now)` is the origin of the receiver's window (messages.Inbox.at, WINDOW_STEPS): in lockstep the
step being computed, in realtime the step the drone's own clock allows since it announced READY (`start_clock`):
the simulator starts only after every READY and begins step s no earlier than s dt after its start, so no real
message of a later step can exist yet.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

INITIAL_TAG = (0, 0)


def consumed_tag(k: int, rounds: int) -> tuple:
    """Tag of the neighbour messages that global round k (= t R + r) consumes."""
    if k == 0:
        return INITIAL_TAG
    return ((k - 1) // rounds, (k - 1) % rounds + 1)


def round_index(tag: tuple, rounds: int) -> int:
    """Global round that consumes a message tagged `tag` (INITIAL_TAG or (t, r) with r in 1..R)."""
    return int(tag[0]) * rounds + int(tag[1])


class TagBuffer:
    """Neighbour messages of one receiver, by the tag of the round that will consume them."""

    def __init__(self, owner: int, neighbors: Sequence[int]):
        self.owner = int(owner)
        self.neighbors = tuple(sorted(int(j) for j in neighbors))
        self.due: dict[tuple, dict] = {}          # tag -> {sender: message}

    def put(self, tag: tuple, message) -> None:
        self.put_all(tag, (message,))

    def put_all(self, tag: tuple, messages) -> None:
        """put(tag, m) for each m of `messages`, in order (one call for a round's messages)."""
        got = self.due.get(tag)
        if got is None:
            got = self.due[tag] = {}
        for message in messages:
            got[int(message.sender)] = message

    def complete(self, tag: tuple) -> bool:
        """Every neighbour's message for `tag` is here."""
        return len(self.due.get(tag, ())) >= len(self.neighbors)

    def take(self, tag: tuple) -> dict:
        """The messages for `tag` ({sender: message}, possibly partial), removed from the buffer."""
        return self.due.pop(tag, None) or {}


class Round(NamedTuple):
    """The inputs of one round that can run now."""
    step: int
    round: int
    sensed: dict        # sensor data of the step, by kind
    messages: list      # neighbour messages (lockstep: one per neighbour, in neighbour order)


class RoundProtocol:
    """What a drone's transport asks of a protocol: `sense(step, kind, data)` and `receive(message)` store
    inputs (a neighbour's message only after the receiver's audit accepted it); `step()` returns the inputs
    of the next round if it can run (and moves on past it), else None."""

    repeats_initial = False     # whether the initial message is sent repeatedly until the run starts
    messages_start_rounds = True   # whether a neighbour's message can make a round runnable (else: sensing only)

    def start_clock(self, now: float) -> None:
        """This drone announced READY at wall time `now` (the realtime clock's origin; lockstep has none)."""

    def repeated_initial(self, message, heard: bool) -> bool:
        """A repeat of a neighbour's initial message that is already here: neither used nor a stale message."""
        return self.repeats_initial and heard and message.tag == INITIAL_TAG

    def admit(self, gate, message) -> str | None:
        """Why the receiver's audit `gate` (messages.Inbox) rejects a neighbour `message`, or None: then it is
        its sender's latest (`gate.latest`) and goes to `receive`."""
        why = gate.reason(message)
        if why is None:
            gate.latest[int(message.sender)] = message
        return why


class Lockstep(RoundProtocol):
    """One drone in a lockstep run: step t, round r, and what arrived early (see module docstring). With
    reliable QoS the initial message is sent once."""

    def __init__(self, own_id: int, neighbors: Sequence[int], rounds: int, kinds=("bearings", "proximity")):
        self.inbox = TagBuffer(own_id, neighbors)
        self.neighbors = self.inbox.neighbors
        self.R = int(rounds)
        self.kinds = tuple(kinds)
        self.t = 0
        self.r = 0
        self.sensed: dict[int, dict] = {}    # step -> {kind: data}

    def current_step(self, now: float | None = None) -> int:
        return self.t

    @property
    def needed_tag(self) -> tuple:
        return consumed_tag(self.t * self.R + self.r, self.R)

    def awaits(self, message) -> bool:
        """A round still to run consumes `message`'s tag, and no message of its sender is held for it."""
        tag = message.tag
        if tag != INITIAL_TAG and not 1 <= tag[1] <= self.R:
            return False
        return (round_index(tag, self.R) >= self.t * self.R + self.r
                and int(message.sender) not in self.inbox.due.get(tag, ()))

    def admit(self, gate, message) -> str | None:
        """The audit's answer, except that a message older than its sender's latest is taken while a round
        still awaits it: the rounds' inputs must not depend on arrival order, and a sender's messages can
        arrive out of order (with --auth, a verified copy of a later round, replayed by anyone, can overtake
        the real message before it). Each tag is taken once from each sender: a repeat is `not_newer`."""
        why = super().admit(gate, message)
        return None if why == "not_newer" and self.awaits(message) else why

    def sense(self, step: int, kind: str, data) -> None:
        if step >= self.t:                   # data of a step already computed is of no use
            self.sensed.setdefault(int(step), {})[kind] = data

    def receive(self, message) -> None:
        self.inbox.put(message.tag, message)

    def step(self) -> Round | None:
        sensed = self.sensed.get(self.t, {})
        tag = self.needed_tag
        if len(sensed) < len(self.kinds) or not self.inbox.complete(tag):
            return None
        got = self.inbox.take(tag)
        out = Round(self.t, self.r, sensed, [got[j] for j in self.neighbors])
        if self.r < self.R - 1:
            self.r += 1
        else:
            del self.sensed[self.t]
            self.t += 1
            self.r = 0
        return out


class Realtime(RoundProtocol):
    """One drone in a realtime run: the newest sensor data of each kind; step t is answered once, when the
    newest data of every kind is of step t and t is newer than the last step answered. With best effort the
    initial message is repeated until the run starts."""

    repeats_initial = True
    messages_start_rounds = False   # step() waits for a new step's sensor data; messages only join it

    def __init__(self, kinds=("bearings", "proximity"), optional=(), dt: float = 0.0):
        self.dt = float(dt)
        self.t0 = None                       # wall time of this drone's first READY (start_clock)
        self.kinds = tuple(kinds)
        self.optional = tuple(optional)
        self.latest: dict[str, tuple] = {}   # kind -> (step, data)
        self.fresh: list = []                # messages accepted since the last answer
        self.acted_step = -1

    def start_clock(self, now: float) -> None:
        if self.t0 is None:
            self.t0 = float(now)

    def current_step(self, now: float) -> int:
        """The newest step that can have begun by wall time `now` (0 before READY)."""
        if self.t0 is None or self.dt <= 0.0:
            return 0
        return int((now - self.t0) / self.dt)

    def sense(self, step: int, kind: str, data) -> None:
        # data of an older step than the newest of its kind (late, or a real message replayed late) never
        # displaces the newer: it would only make the kinds disagree and the newer step go unanswered
        if kind in self.latest and step < self.latest[kind][0]:
            return
        self.latest[kind] = (int(step), data)

    def receive(self, message) -> None:
        self.fresh.append(message)

    def step(self) -> Round | None:
        if not all(k in self.latest for k in self.kinds):
            return None
        steps = {self.latest[k][0] for k in self.kinds}
        if len(steps) != 1:
            return None
        step = steps.pop()
        if step <= self.acted_step:
            return None
        self.acted_step = step
        fresh, self.fresh = self.fresh, []
        sensed = {k: self.latest[k][1] for k in self.kinds}
        for k in self.optional:
            s, d = self.latest.get(k, (None, None))
            sensed[k] = d if s == step else None
        return Round(step, 0, sensed, fresh)
