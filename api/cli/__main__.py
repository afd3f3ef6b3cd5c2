"""``python -m api.cli``: the same as the ``formation`` command."""

import sys

try:
    from api.cli.main import main
except KeyboardInterrupt:  # Ctrl-C before the command even started: still one line and 130
    print("interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
