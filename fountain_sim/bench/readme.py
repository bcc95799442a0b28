"""Generated README sections: the text between a ``<!-- NAME:begin ... -->`` line and ``<!-- NAME:end -->``
belongs to the ``fountain_bench`` commands that write it (numbers in the README come from a command)."""
from __future__ import annotations

from pathlib import Path
from typing import Callable


def rewrite_section(readme: Path, name: str, edit: Callable[[str], str]) -> None:
    """Replace section ``name``'s body (the lines after its begin line, up to its end marker) by
    ``edit(old_body)``; the file is replaced atomically, so a failed run never leaves half a README."""
    text = readme.read_text()
    begin, end = text.find(f"<!-- {name}:begin"), text.find(f"<!-- {name}:end -->")
    if begin < 0 or end < begin:
        raise RuntimeError(f"{readme}: no '<!-- {name}:begin ... -->' ... '<!-- {name}:end -->' section")
    head_end = text.index("\n", begin) + 1
    tmp = readme.with_suffix(".md.tmp")
    tmp.write_text(text[:head_end] + edit(text[head_end:end]) + text[end:])
    tmp.replace(readme)
