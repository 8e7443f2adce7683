import sys

from violinist.cli import main

sys.exit(main())
