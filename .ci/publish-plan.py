#!/usr/bin/env python3
"""The crates meant for crates.io, in the order docs/releasing.md publishes them.

Reads `cargo metadata` (on stdin) and the `cargo publish -p CRATE` lines of
docs/releasing.md, and fails unless:

- the publish lines name exactly the workspace members without `publish = false`;
- each crate comes after every workspace crate it depends on (normal, build or dev: cargo
  keeps versioned dev-dependencies in the published manifest, so they must be on crates.io
  first);
- no published crate depends on an unpublished one (except as an unversioned dev-dependency,
  which cargo drops when packaging).

Prints the publishable crates in that order, one a line, then `--exclude NAME` lines for the
unpublished members (for `cargo package --workspace`), after a line `--`.
"""

import json
import re
import sys
from pathlib import Path

RELEASING = Path(__file__).resolve().parent.parent / "docs" / "releasing.md"


def fail(msg: str) -> None:
    print(f"publish-plan: {msg}", file=sys.stderr)
    sys.exit(1)


def main() -> None:
    meta = json.load(sys.stdin)
    members = set(meta["workspace_members"])
    packages = {p["name"]: p for p in meta["packages"] if p["id"] in members}
    # `publish = false` is an empty list of registries; absent is null
    published = {n for n, p in packages.items() if p["publish"] is None or p["publish"]}
    unpublished = sorted(set(packages) - published)

    order = re.findall(r"^cargo publish -p ([A-Za-z0-9_-]+)", RELEASING.read_text(), re.M)
    if len(order) != len(set(order)):
        fail(f"{RELEASING.name} publishes a crate twice: {order}")
    if set(order) != published:
        fail(
            f"{RELEASING.name} publishes {sorted(order)}, the workspace's publishable crates "
            f"are {sorted(published)}"
        )
    for i, name in enumerate(order):
        for dep in packages[name]["dependencies"]:
            dep_name = dep["name"]
            if dep_name not in packages or dep.get("path") is None:
                continue
            if dep_name not in published:
                if dep["kind"] == "dev" and dep.get("req") in (None, "*"):
                    continue
                fail(f"{name} depends on {dep_name}, which has publish = false")
            if dep_name not in order[:i]:
                kind = dep["kind"] or "normal"
                fail(f"{RELEASING.name} publishes {name} before its {kind} dependency {dep_name}")
    print("\n".join(order))
    print("--")
    for name in unpublished:
        print(f"--exclude\n{name}")


if __name__ == "__main__":
    main()
