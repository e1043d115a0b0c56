"""The native plant library (fmus/native/plant_model.c) compiled with the system cc and called with ctypes.

build_plant_lib(directory) compiles the library and a small shim, generated here from PlantParams'
fields, into one shared object: the shim fills plant_params from a row of doubles (so a field the C
struct lacks fails the build) and runs a C loop over an input table for the benchmark.
NativePlant drives it like ForkliftPlantModel: step(h, inputs), outputs(), and raw state copies.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from dataclasses import asdict, fields
from pathlib import Path
from typing import Sequence

from forklift_cosim.plant.model import INPUT_NAMES, OUTPUT_NAMES
from forklift_cosim.plant.params import CONFIGURATIONS, MODELS, PlantParams

SOURCE_DIR = Path(__file__).resolve().parents[2] / "fmus" / "native"
# ISO C99 (no fused multiply-add contraction, which would change the rounding), as the header asks.
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-pedantic", "-Werror")
INT_FIELDS = ("configuration", "model", "thermal_model", "noise_seed", "steer_encoder_counts",
              "drive_encoder_counts")
FIELD_NAMES = tuple(f.name for f in fields(PlantParams))


class NativeError(Exception):
    """A nonzero status of the library, with its message."""

    def __init__(self, status: int, message: str):
        self.status = status
        super().__init__(message)


def _shim_source() -> str:
    assign = []
    for i, name in enumerate(FIELD_NAMES):
        cast = "(int)" if name in INT_FIELDS else ""
        assign.append(f"    p->{name} = {cast}v[{i}];")
    return "\n".join([
        '#include "plant_model.h"',
        "#include <string.h>",
        "size_t shim_state_size(void) { return sizeof(plant_state); }",
        "size_t shim_params_size(void) { return sizeof(plant_params); }",
        "void shim_fill_params(plant_params *p, const double *v) {",
        "    memset(p, 0, sizeof *p);",
        *assign,
        "}",
        "/* Steps through `rows` input rows (PLANT_N_INPUTS each) `count` times in all, outputs after each",
        "   step into `outputs`: the benchmark's C loop. Returns the first nonzero status, else 0. */",
        "int shim_run(plant_state *s, const plant_params *p, double h, const double *inputs, long rows,",
        "             long count, double *outputs) {",
        "    long i;",
        "    for (i = 0; i < count; i++) {",
        "        int status = plant_step(s, p, h, inputs + (i % rows) * PLANT_N_INPUTS, 0, 0);",
        "        if (status) return status;",
        "        plant_outputs(s, p, outputs);",
        "    }",
        "    return 0;",
        "}",
        "",
    ])


def build_plant_lib(directory: Path) -> Path:
    """Compile fmus/native/plant_model.c (and law_support.c, its law_square) with the shim into
    directory/libplant_model.so."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise FileNotFoundError("no C compiler (cc) on PATH")
    directory.mkdir(parents=True, exist_ok=True)
    shim = directory / "plant_shim.c"
    shim.write_text(_shim_source())
    library = directory / "libplant_model.so"
    subprocess.run([compiler, *CFLAGS, f"-I{SOURCE_DIR}", "-o", str(library), str(SOURCE_DIR / "plant_model.c"),
                    str(SOURCE_DIR / "law_support.c"), str(shim), "-lm"], check=True, capture_output=True, text=True)
    return library


def param_row(params: PlantParams) -> list[float]:
    """PlantParams as the shim's row of doubles: enumerations as their 1-based FMI values."""
    values = asdict(params)
    values["configuration"] = CONFIGURATIONS.index(params.configuration) + 1
    values["model"] = MODELS.index(params.model) + 1
    return [float(values[name]) for name in FIELD_NAMES]


class PlantLib:
    """The loaded shared object with its prototypes."""

    def __init__(self, path: Path):
        lib = self.lib = ctypes.CDLL(str(path))
        p, d, sz = ctypes.c_void_p, ctypes.c_double, ctypes.c_size_t
        lib.shim_state_size.restype = lib.shim_params_size.restype = sz
        lib.shim_fill_params.argtypes = [p, ctypes.POINTER(d)]
        lib.plant_reset.argtypes = [p, p, ctypes.c_char_p, sz]
        lib.plant_validate.argtypes = [p, ctypes.c_char_p, sz]
        lib.plant_step.argtypes = [p, p, d, ctypes.POINTER(d), ctypes.c_char_p, sz]
        lib.plant_outputs.argtypes = [p, p, ctypes.POINTER(d)]
        lib.shim_run.argtypes = [p, p, d, ctypes.POINTER(d), ctypes.c_long, ctypes.c_long, ctypes.POINTER(d)]
        self.state_size = lib.shim_state_size()
        self.params_size = lib.shim_params_size()
        self.input_names = tuple(s.decode() for s in (ctypes.c_char_p * len(INPUT_NAMES)).in_dll(lib, "plant_input_names"))
        self.output_names = tuple(s.decode() for s in (ctypes.c_char_p * len(OUTPUT_NAMES)).in_dll(lib, "plant_output_names"))

    def params(self, params: PlantParams) -> ctypes.Array:
        buffer = ctypes.create_string_buffer(self.params_size)
        row = param_row(params)
        self.lib.shim_fill_params(buffer, (ctypes.c_double * len(row))(*row))
        return buffer

    def validate(self, params: PlantParams) -> tuple[int, str]:
        message = ctypes.create_string_buffer(256)
        status = self.lib.plant_validate(self.params(params), message, 256)
        return status, message.value.decode()


class NativePlant:
    """ForkliftPlantModel's interface on the C library: step(h, inputs), outputs(), get/set_state."""

    def __init__(self, lib: PlantLib, params: PlantParams):
        self._lib, self._c = lib, lib.lib
        self._params = lib.params(params)
        self._state = ctypes.create_string_buffer(lib.state_size)
        self._message = ctypes.create_string_buffer(256)
        self._inputs = (ctypes.c_double * len(INPUT_NAMES))()
        self._outputs = (ctypes.c_double * len(OUTPUT_NAMES))()
        self._check(self._c.plant_reset(self._state, self._params, self._message, 256))

    def _check(self, status: int) -> None:
        if status:
            raise NativeError(status, self._message.value.decode())

    def step(self, h: float, inputs: Sequence[float]) -> None:
        self._inputs[:] = [float(v) for v in inputs]
        self._check(self._c.plant_step(self._state, self._params, h, self._inputs, self._message, 256))

    def outputs(self) -> list[float]:
        self._c.plant_outputs(self._state, self._params, self._outputs)
        return list(self._outputs)

    def get_state(self) -> bytes:
        return self._state.raw

    def set_state(self, raw: bytes) -> None:
        ctypes.memmove(self._state, raw, len(raw))

    @staticmethod
    def table(rows: Sequence[Sequence[float]]) -> tuple[ctypes.Array, int]:
        """Input rows (INPUT_NAMES order) as the C loop's flat table, and their number."""
        flat = [float(v) for row in rows for v in row]
        return (ctypes.c_double * len(flat))(*flat), len(rows)

    def run(self, h: float, table: tuple[ctypes.Array, int], count: int) -> None:
        """count steps of h through the C loop, cycling over the rows of table (from table())."""
        values, rows = table
        self._check(self._c.shim_run(self._state, self._params, h, values, rows, count, self._outputs))
