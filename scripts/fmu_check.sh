#!/usr/bin/env bash
# Runs the FMI Compliance Checker (modelica-tools/FMUComplianceChecker, FMI 1.0/2.0) on quadcopter.fmu,
# both interfaces: Model Exchange (-k me) and Co-Simulation (-k cs), and fails unless each reports
# 0 warnings and 0 errors. Not part of scripts/test.sh: the checker's sources (and FMI Library 2.0.3's)
# come from GitHub, which CI cannot reach. Build it once (cmake from PyPI works: pip install "cmake<4"):
#   git clone https://github.com/modelica-tools/FMUComplianceChecker src
#   git clone -b 2.0.3 https://github.com/modelon-community/fmi-library src/FMIL
#   (in src/CMakeLists.txt replace the fmil GIT_REPOSITORY/GIT_TAG lines by DOWNLOAD_COMMAND "")
#   mkdir build && cd build && cmake ../src -DFMUCHK_FMI_PLATFORM=linux64 -DCMAKE_POLICY_VERSION_MINIMUM=3.5 \
#     -DCMAKE_C_FLAGS="-fcommon -Wno-implicit-function-declaration -Wno-int-conversion -Wno-incompatible-pointer-types" \
#     && make install          # -> ../install/fmuCheck.linux64
# Usage: bash scripts/fmu_check.sh PATH/TO/fmuCheck.linux64
set -euo pipefail
cd "$(dirname "$0")/.."
checker="${1:?usage: bash scripts/fmu_check.sh PATH/TO/fmuCheck.linux64}"
bash scripts/fmu.sh target/fmu/quadcopter.fmu
out="$(mktemp -d)"
for kind in me cs; do
  "$checker" -k "$kind" -s 10 -h 0.001 -l 3 -o "$out/$kind.csv" target/fmu/quadcopter.fmu > "$out/$kind.log" 2>&1 || true
  if grep -q "0 Warning(s)" "$out/$kind.log" && grep -qE "^\s*0 Error\(s\)" "$out/$kind.log" \
     && ! grep -qE "^\s*[1-9][0-9]* Error\(s\)" "$out/$kind.log"; then
    echo "fmuCheck -k $kind: 0 warnings, 0 errors ($(($(wc -l < "$out/$kind.csv") - 1)) result rows)"
  else
    cat "$out/$kind.log"
    echo "fmuCheck -k $kind: problems (log above)" >&2
    exit 1
  fi
done
