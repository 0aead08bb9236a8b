"""``focusnav scenarios``: list the shipped scenarios."""

from __future__ import annotations

import argparse
import json
from typing import Any

HELP = "list the shipped simulator scenarios"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "scenarios",
        help=HELP,
        description=HELP + " (one per experiment "
        "of the paper, plus empty-floor, the default of `focusnav sim`).",
    )
    p.add_argument("--json", action="store_true", help="print [{name, description}] on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from focusnav.sim.scenarios import list_scenarios

    items = list_scenarios()
    if args.json:
        print(json.dumps(items, indent=2))
    else:
        width = max(len(i["name"]) for i in items)
        for i in items:
            print(f"{i['name']:<{width}}  {i['description']}")
    return 0
