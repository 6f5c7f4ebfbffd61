"""What a stage of the pipeline returns: the step went on, or why the run ends there.

The stages are kernels (models/kernel.py): they return integer codes, and harness/loop.py
turns a code into the run's typed `Failure` (status, reason, time) with one table
(`failure_of_step`), at the step where it happened.
"""

from __future__ import annotations

GO = 0  # the stage is done; the step goes on
SAMPLED = 1  # the last sample (the run's end, or a stop signal): sampled and checked
PLANT = 2  # the plant failed: (plant code, figure) of harness/plants/failures.py
DIVERGED = 3  # the position error is beyond the bound; figure: the error [m]
ESTIMATE_NOT_FINITE = 4  # the filter's estimate is not finite
INPUT_NOT_FINITE = 5  # the controller's input is not finite
CONTROLLER = 6  # the controller refused the step: its own code and figures
FILTER = 7  # the filter refused the step: its own code and figures
