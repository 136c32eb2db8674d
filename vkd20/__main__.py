import sys

from vkd20.cli import main

sys.exit(main())
