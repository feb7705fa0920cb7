#!/usr/bin/env bash
# Installs what nulltrack builds with, if any of it is missing: a C++ compiler for the
# bridge, OpenVDB 10 (headers and library), the Boost headers it includes, and OpenVDB's
# tools (vdb_print, used by the tests as an independent reader).
#   scripts/setup.sh           what the build needs
#   scripts/setup.sh --tests   and what the test suite runs beside nulltrack: Debian's
#                              slurm-wlm and pip's openjd-cli (into $OPENJD_VENV) for the
#                              scheduler tests, Debian's blender for the comparison with
#                              Blender's own renders (and its compositor reading our EXR
#                              layers), pip's OpenEXR, pytest, numpy and usd-core (into
#                              $NULLTRACK_PY_VENV: the Python module's tests, Pixar's USD
#                              writing their stages, a reader of our EXR layers, and a
#                              validator of the scene format's JSON Schema)
set -euo pipefail
missing=()
command -v c++ >/dev/null 2>&1 || missing+=(g++)
[ -f /usr/include/openvdb/openvdb.h ] || missing+=(libopenvdb-dev)
[ -f /usr/include/boost/version.hpp ] || missing+=(libboost-dev)
command -v vdb_print >/dev/null 2>&1 || missing+=(libopenvdb-tools)
tests=false
[ "${1:-}" = "--tests" ] && tests=true
if $tests; then
    command -v slurmctld >/dev/null 2>&1 || missing+=(slurm-wlm)
    command -v blender >/dev/null 2>&1 || missing+=(blender)
    python3 -c 'import venv' >/dev/null 2>&1 || missing+=(python3-venv)
fi
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing ${missing[*]}" >&2
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
fi
if $tests; then
    venv=${OPENJD_VENV:-/tmp/nulltrack-openjd-venv}
    if [ ! -x "$venv/bin/openjd" ]; then
        echo "setup: installing openjd-cli into $venv" >&2
        python3 -m venv "$venv"
        "$venv/bin/pip" install -q openjd-cli
    fi
    py=${NULLTRACK_PY_VENV:-/tmp/nulltrack-py-venv}
    if ! "$py/bin/python" -c 'import OpenEXR, pytest, numpy, pxr, jsonschema' >/dev/null 2>&1; then
        echo "setup: installing OpenEXR's Python reader, pytest, numpy, usd-core and jsonschema into $py" >&2
        python3 -m venv "$py"
        "$py/bin/pip" install -q openexr pytest numpy usd-core jsonschema
    fi
fi
