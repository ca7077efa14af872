"""``python -m testbed.study.report export SRC DST [--note TEXT]`` (:func:`.export.main`)."""

import sys

from testbed.study.report.export import main

sys.exit(main())
