"""Session settings for the test suite.

Under pytest-xdist each worker takes one core for torch and ONNX Runtime (and so do the vexm
processes the tests start): two workers each running two threads on a two-core machine run
several times slower than one thread each. A value already set in the environment is kept."""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
