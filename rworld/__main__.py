import sys

from rworld.cli import main

sys.exit(main())
