"""``python -m dlr_hand_control.kernels``: compile the numba kernels into their cache now.

numba compiles a kernel at its first call and caches the machine code beside the source
(``__pycache__``). Without this, the first ``hand_sim``, ``joint_controller`` or offline
experiment after an install pays the compilation (3-10 s per process, several processes at
once in a bringup). ``make venv`` runs this once; later starts load the cache in well under a
second. Prints what it compiled and how long it took.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence


def warm() -> list[tuple[str, float]]:
    """Call every kernel once; (what, seconds) per kernel group."""
    import numpy as np

    from dlr_hand_control.control import load_controller_config
    from dlr_hand_control.control.compiled import CompiledController
    from dlr_hand_control.experiments.fast_loop import FastClosedLoop
    from dlr_hand_sim.plant import HandPlant, default_plant_params
    from dlr_hand_sim.plant.compiled import CompiledPlant

    params = default_plant_params()
    plant = HandPlant(params)
    config = load_controller_config(None, params.joint_names)
    timings = [('plant (hand_sim)', CompiledPlant(plant).warm_up()),
               ('controller (joint_controller)', CompiledController(config).warm_up())]
    started = time.perf_counter()
    FastClosedLoop(plant, config).run(np.zeros(params.joint_count), 2, record=False)
    timings.append(('offline closed loop (experiments, sweeps)',
                    time.perf_counter() - started))
    return timings


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = argparse.ArgumentParser(
        prog='python -m dlr_hand_control.kernels',
        description='Compile the numba kernels (plant, controller, offline loop) into their '
                    'cache, so that no node or experiment compiles them at its start.')
    parser.parse_args(argv)
    from dlr_hand_sim.plant.fast import COMPILED

    if not COMPILED:
        print('numba is not installed: the nodes run the numpy reference code')
        return 0
    print('compiling the numba kernels (first run after an install: up to a minute) ...',
          flush=True)
    total = 0.0
    for what, seconds in warm():
        print(f'  {what}: {seconds:.1f} s', flush=True)
        total += seconds
    print(f'kernels ready in {total:.1f} s (cached; later starts load them)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
