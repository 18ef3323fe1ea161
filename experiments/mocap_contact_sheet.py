"""Contact sheet of a rendered mocap suite: first and middle frame of every sequence with the
ground-truth joints drawn (red: the subject's left, blue: its right, yellow: spine and head).

    python experiments/mocap_contact_sheet.py data/mocap outputs/mocap_contact_sheet.png

(the same as ``python -m eetorch.synth --config-name synth_mocap contact_sheet=PNG``, without
rendering).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from eetorch.synth.contact_sheet import contact_sheet


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite", type=Path, nargs="?", default=Path("data/mocap"))
    ap.add_argument("out", type=Path, nargs="?", default=Path("outputs/mocap_contact_sheet.png"))
    ap.add_argument("--columns", type=int, default=4)
    a = ap.parse_args()
    print(contact_sheet(a.suite, a.out, a.columns))


if __name__ == "__main__":
    main()
