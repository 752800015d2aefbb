"""What the scripts share about their command lines: how a refusal ends, and counts that argparse's
`type=int` lets through."""

from __future__ import annotations

import argparse
import sys

BAD_INPUT = 2  # the exit status of a refusal (bad input, bad config); 3 is kept for episodes that ended in errors


def fail(problem: object, status: int = BAD_INPUT) -> int:
    """Print `error: <problem>` to stderr, one line, and return the exit status for main() to return.

    Every script ends a refusal this way, so that its message and status have one form for the user,
    the tests and a calling shell alike."""
    print(f"error: {problem}", file=sys.stderr)
    return status


def below_minimum(args: argparse.Namespace, **minimum: int) -> str | None:
    """The first of `args`' counts (by dest name) given below its minimum, as a one-line error, or None.

    A count of 0 or less is no request at all (0 demos, 0 steps, -5 episodes): refusing it at once
    beats a default silently taken in its place, or a failure deep inside the run."""
    for dest, least in minimum.items():
        value = getattr(args, dest)
        if value is not None and value < least:
            flag = "--" + dest.replace("_", "-")
            return f"{flag} {value}: must be at least {least}; fix: pass {flag} {least} or more, or leave it out for its default"
    return None


def config_below_minimum(cfg: dict, minimum: dict[str, int]) -> str | None:
    """As below_minimum, for config values by dotted key (`train.batch_size`), as --set gives them: the
    first one that is not a whole number at least its minimum, as a one-line error, or None. A batch of
    0 trained to exit 0 with no data seen; others failed deep inside Lightning with a traceback."""
    for key, least in minimum.items():
        node = cfg
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if node is None:
            continue
        if isinstance(node, bool) or not isinstance(node, int) or node < least:
            return (f"{key} {node!r}: must be a whole number, at least {least}; fix: pass --set {key}=N with N >= {least}, "
                    "or leave it at its default")
    return None
