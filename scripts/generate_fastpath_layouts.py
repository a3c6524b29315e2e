"""Write or check hexdoor_env/_fastpath_layouts.h, the C header generated from the layout table.

The packed float64 arrays that the C kernels (hexdoor_env/_fastpath.c) read and the Python code
writes have one layout table, hexdoor_env/fastpath_layouts.py; this writes its header::

    python scripts/generate_fastpath_layouts.py --write   # after editing the table
    python scripts/generate_fastpath_layouts.py --check   # exit 1 if the header is out of date

(A script rather than ``python -m hexdoor_env.fastpath_layouts``: the package imports that module
on its way in, and ``-m`` would run it a second time.)
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hexdoor_env.fastpath_layouts import main

if __name__ == "__main__":
    sys.exit(main())
