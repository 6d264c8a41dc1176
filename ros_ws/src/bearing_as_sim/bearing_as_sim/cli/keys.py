"""`python -m bearing_as_sim.keys create DIR --n N`: a keystore for signed messages (bringup --auth
--keystore DIR), for runs whose processes are started on several hosts; `check DIR --n N` loads every key of
one, as a bringup would. Layout and rules: bearing_as_agent.keystore; which file goes to which host:
docs/ros.md, "Authenticated messages"."""
from __future__ import annotations

import argparse

from bearing_as_agent import keystore
from bearing_as_sim.cli.common import CliError, run_cli


def build_parser():
    parser = argparse.ArgumentParser(prog="python -m bearing_as_sim.keys", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in (("create", "write a fresh keystore (DIR new or empty)"),
                       ("check", "load every key of a keystore as a bringup of n drones would")):
        p = sub.add_parser(name, help=text)
        p.add_argument("dir")
        p.add_argument("--n", type=int, required=True, help="number of drones of the runs")
    return parser


def main(argv=None) -> int:
    def _main(av):
        args = build_parser().parse_args(av)
        try:
            if args.command == "create":
                path = keystore.create(args.dir, args.n)
                print(f"keystore for n = {args.n}: {path} (every host), private/<identity>.key (only its host)")
            else:
                keystore.load(args.dir, args.n, keystore.identities(args.n))
                print(f"keystore {args.dir}: {args.n + 1} keys, all valid")
        except keystore.KeystoreError as exc:
            raise CliError(str(exc)) from None
        return 0

    return run_cli(_main, argv)
