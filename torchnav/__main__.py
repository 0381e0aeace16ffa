import sys

from torchnav.cli import main

sys.exit(main())
