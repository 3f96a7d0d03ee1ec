"""Tools beside the stack: ``wander netft-sim``, ``certs``, ``foxglove-layout``, ``keys``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parsers(sub) -> None:
    _netft_sim_parser(sub)
    _certs_parser(sub)
    _foxglove_layout_parser(sub)
    _keys_parser(sub)


def _netft_sim_parser(sub) -> None:
    """Named in ``wander --help`` only: ``main`` hands ``wander netft-sim ...`` to the simulator's own
    parser (wander.evaluation.devices.netft_sim) before this one parses anything."""
    p = sub.add_parser("netft-sim", help="a simulated ATI Net F/T device (UDP RDT + HTTP config), for tests and demos",
                       add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER, help="see wander netft-sim --help")


def _certs_parser(sub) -> None:
    p = sub.add_parser("certs", help="make a lab CA, a robot certificate and workstation certificates (openssl)")
    p.add_argument("--out", default="certs")
    p.add_argument("--robot-host", action="append", default=[], help="the robot's address or name (repeatable)")
    p.add_argument("--workstation", action="append", default=[], help="a workstation identity (repeatable)")
    p.set_defaults(fn=cmd_certs)


def cmd_certs(args) -> int:
    from wander.consoles.certs import ca_private_dir, make_certs

    made = make_certs(Path(args.out), args.robot_host, args.workstation)
    print(f"made in {args.out}/ (hand out ca.pem to every host, and each host its own .pem and .key):")
    for path in made:
        print(f"  {path}")
    print(f"the CA's key is in {ca_private_dir(Path(args.out))}/ca.key: it signs new identities. Keep it on this "
          "computer only (or offline); never copy it to the robot or a workstation.")
    return 0


def _foxglove_layout_parser(sub) -> None:
    p = sub.add_parser("foxglove-layout", help="the Foxglove layout (|F| and speed, path, safety, parameters) for a robot id")
    p.add_argument("--robot-id", default="wander1")
    p.add_argument("-o", "--output", metavar="FILE", help="write it there (default: print it)")
    p.set_defaults(fn=cmd_foxglove_layout)


def cmd_foxglove_layout(args) -> int:
    from wander.consoles.foxglove_layout import layout_json

    text = layout_json(args.robot_id)
    if args.output:
        Path(args.output).write_text(text)
        print(f"{args.output}: the Foxglove layout for robot {args.robot_id!r} (Foxglove: Layouts, Import from file)")
    else:
        sys.stdout.write(text)
    return 0


def _keys_parser(sub) -> None:
    p = sub.add_parser("keys", help="print the key-expression table (Markdown)")
    p.set_defaults(fn=cmd_keys)


def cmd_keys(args) -> int:
    from wander.bus.contract import markdown_table

    print(markdown_table())
    return 0
