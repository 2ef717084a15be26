"""Test-suite settings.

The first plan of a kind on a machine says on stderr that it compiles (sraf.search.compiling);
which test compiles a kernel first depends on the order the tests run in, so the suite
silences that notice (here, and in the subprocesses the tests start) and tests/test_compiling.py
turns it on where it is what is tested.
"""

import os

os.environ["SRAF_COMPILE_NOTICE"] = "0"
