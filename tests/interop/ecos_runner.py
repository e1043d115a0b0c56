"""Run an SSP in Ecos (ecospy) and print sampled Real values as JSON; run as a subprocess by test_ecos.py.

A process of its own: ecospy's library needs libtbb loaded first (the `tbb` wheel puts it in
sys.prefix/lib, outside the loader's path), loads the FMUs into its host, and a fault there must
not take the test process down. Ecos reports a load or init error as a Python exception: the
message is printed on stderr and the exit code is 1.

usage: ecos_runner.py SSP BASE_STEP_S STEPS_PER_SAMPLE SAMPLES PARAMETER_SET INSTANCE::VARIABLE...
"""

from __future__ import annotations

import ctypes
import json
import os
import sys

TBB_LIBRARY = "libtbb.so.12"  # what ecospy's libecosc.so is linked against


def main(argv: list[str]) -> int:
    ssp, base_step, per_sample, samples, parameter_set, *identifiers = argv
    ctypes.CDLL(os.path.join(sys.prefix, "lib", TBB_LIBRARY), mode=ctypes.RTLD_GLOBAL)
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    try:
        simulation = EcosSimulation(step_size=float(base_step), ssp_path=ssp)
        simulation.init(parameter_set=parameter_set or None)
        rows = []
        for _ in range(int(samples)):
            simulation.step(int(per_sample))
            rows.append([simulation.get_real(identifier) for identifier in identifiers])
        end = simulation.get_time()
        simulation.terminate()
    except Exception as error:  # ecospy raises a bare Exception with Ecos's last error
        print(f"ecos: {error}", file=sys.stderr)
        return 1
    print(json.dumps({"rows": rows, "end_time": end}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
