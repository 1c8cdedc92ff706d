import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))  # trajair_train
sys.path.insert(0, HERE)  # reference_restatement

SHARED = os.path.normpath(os.path.join(HERE, "..", "..", "..", "shared"))
SAMPLE = os.path.join(HERE, "data", "7days1-scene-sample.txt")

needs_shared = pytest.mark.skipif(
    not os.path.isdir(os.path.join(SHARED, "data", "trajair")), reason="needs ../shared"
)
