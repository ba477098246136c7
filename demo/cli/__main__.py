"""``python -m demo.cli COMMAND ...``: the same as the ``mrfetch`` entry point."""
import sys

from demo.cli.main import main

sys.exit(main())
