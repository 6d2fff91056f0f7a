"""rowbot-identify: theta1..theta6 of eq. 1 from a robot's log (:func:`rowbot_env.identify`).

Prints theta with standard errors and intervals, says which parameters the log does not
excite, and (``--json``) writes the result. The log format is documented in
:mod:`rowbot_env.identification.robot_log` (CSV columns ``t, u, omega, u_ref,
omega_ref`` in SI units, optional ``x, y, psi``).

Exit codes: 0 identified, 2 a bad log or bad arguments (the message names the problem).

Usage: ``rowbot-identify LOG.csv [--lam 5] [--delay auto] [--command-limit U W]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import asdict

import rowbot_env


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="rowbot-identify", description=__doc__.split("\n\n")[0],
        epilog="Log columns: " + ", ".join(
            f"{n} [{u}]" for n, u in rowbot_env.identification.REQUIRED_COLUMNS.items())
        + "; optional x [m], y [m], psi [rad].")
    parser.add_argument("log", help="the CSV log")
    parser.add_argument("--lam", type=float, default=5.0,
                        help="lambda [1/s] of the filters (s + lambda)^n (default 5)")
    parser.add_argument("--order", type=int, default=2, help="n, 1 to 4 (default 2)")
    parser.add_argument("--delay", default="auto",
                        help="command delay [s] or 'auto' (default)")
    parser.add_argument("--max-delay", type=float, default=0.2,
                        help="[s] the longest delay 'auto' tries (default 0.2)")
    parser.add_argument("--command-limit", type=float, nargs=2, metavar=("U_MAX", "W_MAX"),
                        help="[m/s] [rad/s] the motor controller's command limits")
    parser.add_argument("--confidence", type=float, default=0.95)
    parser.add_argument("--json", metavar="PATH", help="also write the result as JSON")
    args = parser.parse_args(argv)
    delay: float | str = args.delay
    if delay != "auto":
        try:
            delay = float(delay)
        except ValueError:
            print(f"rowbot-identify: --delay must be a number of seconds or 'auto', got "
                  f"{args.delay!r}", file=sys.stderr)
            return 2
    try:
        estimate = rowbot_env.identify(
            args.log, lam=args.lam, filter_order=args.order, delay=delay,
            max_delay=args.max_delay, command_limit=args.command_limit,
            confidence=args.confidence)
    except ValueError as exc:  # LogError is a ValueError, so is a bad argument
        print(f"rowbot-identify: {exc}", file=sys.stderr)
        return 2
    print(estimate.report())
    print("theta for gym.make(..., theta=...) and theta_hat: "
          + "(" + ", ".join(f"{v:.5g}" for v in estimate.theta) + ")")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(asdict(estimate), handle, indent=2, allow_nan=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
