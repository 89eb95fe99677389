"""Which of an FMU's bundled modules the interpreter compiles from source while the FMU runs.

usage: python compiled_modules.py MODEL.fmu FOLDER [EDITED]

Extracts the FMU to FOLDER, optionally appends a comment to the bundled source EDITED (a path
relative to the private package, e.g. ``antislip_fmu/physics/tyre.py``), then instantiates,
initialises, steps and frees the FMU through FMPy, recording every source file the import system
compiles. Prints one JSON line: the compiled files under FOLDER (paths relative to the private
package) and the private package's name.
"""

import json
import sys
from importlib.machinery import SourceFileLoader
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def main():
    path, folder = sys.argv[1], Path(sys.argv[2])
    extract(path, unzipdir=str(folder))
    package = next((folder / "resources").glob("_antislip_*"))
    if len(sys.argv) > 3:
        with open(package / sys.argv[3], "a", encoding="utf-8") as source:
            source.write("\n# edited after the build\n")
    compiled = []
    compile_source = SourceFileLoader.source_to_code

    def recording(self, data, source_path, *args, **kwargs):
        compiled.append(str(source_path))
        return compile_source(self, data, source_path, *args, **kwargs)

    SourceFileLoader.source_to_code = recording
    description = read_model_description(path)
    fmu = FMU2Slave(guid=description.guid, unzipDirectory=str(folder),
                    modelIdentifier=description.coSimulation.modelIdentifier, instanceName="compiled")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 1e-3)
    fmu.terminate()
    fmu.freeInstance()
    inside = [Path(p).resolve().relative_to(package.resolve()).as_posix() for p in compiled
              if Path(p).resolve().is_relative_to(package.resolve())]
    print(json.dumps({"compiled": inside, "package": package.name}))


if __name__ == "__main__":
    main()
