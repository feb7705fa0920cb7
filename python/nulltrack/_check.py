"""Run by nulltrack in a child process before it reads a VDB file or a USD stage (as `python
-m nulltrack._check check-vdb FILE [--grid NAME]...` or `check-usd FILE`): reads it and exits
0, or 1 with the error on stderr, so that a file that crashes a reader takes down only this
process."""

import sys

from nulltrack import _native


def main(argv: list) -> int:
    if len(argv) < 2 or argv[0] not in ("check-vdb", "check-usd"):
        print("error: usage: python -m nulltrack._check check-vdb FILE [--grid NAME]... | check-usd FILE", file=sys.stderr)
        return 2
    file, rest = argv[1], argv[2:]
    if argv[0] == "check-usd" and rest or len(rest) % 2 or any(flag != "--grid" for flag in rest[::2]):
        print("error: expected --grid NAME after a VDB file, nothing after a USD stage", file=sys.stderr)
        return 2
    try:
        if argv[0] == "check-usd":
            _native.check_usd(file)
        else:
            _native.check_vdb(file, rest[1::2])
    except _native.Error as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
