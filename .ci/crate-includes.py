#!/usr/bin/env python3
"""No packaged crate includes a file from outside itself.

Usage: crate-includes.py DIR...  (each DIR an unpacked .crate)

Every `include_str!("…")` and `include_bytes!("…")` with a literal path in a crate's `.rs`
files (tests, benches and doc attributes included) must name a file inside the same
unpacked crate: a path into the repository (`../../docs/…`) compiles in the workspace but
not from the .crate a user downloads. Fails with one line per offending include.
"""

import re
import sys
from pathlib import Path

INCLUDE = re.compile(r'include_(?:str|bytes)!\s*\(\s*"((?:[^"\\]|\\.)*)"\s*\)')


def main() -> None:
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    bad = []
    count = 0
    for arg in sys.argv[1:]:
        root = Path(arg).resolve()
        if not (root / "Cargo.toml").is_file():
            print(f"crate-includes: {arg}: not an unpacked crate (no Cargo.toml)", file=sys.stderr)
            sys.exit(2)
        for src in sorted(root.rglob("*.rs")):
            for m in INCLUDE.finditer(src.read_text(encoding="utf-8", errors="replace")):
                count += 1
                line = src.read_text(encoding="utf-8", errors="replace").count("\n", 0, m.start()) + 1
                target = (src.parent / m.group(1)).resolve()
                where = f"{src.relative_to(root.parent)}:{line}: {m.group(0)}"
                if not target.is_relative_to(root):
                    bad.append(f"{where} names a file outside the crate")
                elif not target.is_file():
                    bad.append(f"{where} names a file the package does not ship")
    for line in bad:
        print(f"crate-includes: {line}", file=sys.stderr)
    if bad:
        sys.exit(1)
    print(f"== {count} include_str!/include_bytes! in {len(sys.argv) - 1} packaged crates, all inside their crate")


if __name__ == "__main__":
    main()
