"""``python -m sphbc``: the sphbc command."""
import sys

from .cli import main

sys.exit(main())
