import sys

from baliza.main import main

sys.exit(main())
