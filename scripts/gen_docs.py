"""Write the README's generated parts from the node definitions (bpy-free).

    python scripts/gen_docs.py          # rewrites the marked blocks of README.md
    python scripts/gen_docs.py --check  # exit 1 if README.md is stale (tests/test_docs.py checks it)

The blocks between ``<!-- generated:NAME -->`` and ``<!-- /generated:NAME -->``
come from ``core.nodedefs``: the node inputs (sockets, spec keys, defaults,
ranges), so the README lists exactly what the nodes, specs and API take.
"""

import argparse
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "addon"))

from lama_layers.core import nodedefs as nd

README = os.path.join(ROOT, "README.md")


def _default(inp):
    if inp.type == nd.MENU:
        return f"`{inp.item(inp.default).id}`"
    if inp.default is None:
        return "–"
    if isinstance(inp.default, tuple):
        return "(" + ", ".join(f"{v:g}" for v in inp.default) + ")"
    return f"{inp.default:g}"


def _range(inp):
    if inp.type == nd.MENU:
        return " \\| ".join(f"`{i.id}`" for i in inp.items)
    if inp.min is None:
        return ""
    return f"[{inp.min:g}, {inp.max:g}]"


def inputs_table():
    lines = []
    for d in nd.NODES.values():
        lines.append(f"**{d.label}** (`{d.kind}`{'' if d.in_specs else ', not in JSON specs'}): {d.doc}.")
        lines.append("")
        lines.append("| socket | spec key | Lama | default | range | |")
        lines.append("| --- | --- | --- | --- | --- | --- |")
        for i in d.inputs:
            key = f"`{i.key}`" if i.in_spec and i.type not in (nd.BUNDLE, nd.SHADER) else "–"
            if d.kind == "layer" and i.key in ("top", "base"):
                key = f"`{i.key}`"
            lines.append(f"| {i.label} | {key} | `{i.lama}` | {_default(i)} | {_range(i)} | {i.doc} |"
                         if i.lama else f"| {i.label} | {key} | | {_default(i)} | {_range(i)} | {i.doc} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


BLOCKS = {"inputs": inputs_table}
_BLOCK = re.compile(r"(<!-- generated:(\w+) -->\n)(.*?)(<!-- /generated:\2 -->)", re.S)


def render(text):
    def repl(m):
        name = m.group(2)
        if name not in BLOCKS:
            raise KeyError(f"README.md: unknown generated block {name!r}")
        return m.group(1) + BLOCKS[name]() + m.group(4)

    return _BLOCK.sub(repl, text)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true")
    args = p.parse_args(argv)
    with open(README, encoding="utf-8") as fh:
        text = fh.read()
    new = render(text)
    if args.check:
        if new != text:
            print("README.md is stale: run python scripts/gen_docs.py")
            return 1
        return 0
    with open(README, "w", encoding="utf-8") as fh:
        fh.write(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
