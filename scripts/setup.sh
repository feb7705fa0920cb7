#!/usr/bin/env bash
# Installs the Debian packages nulltrack builds and tests with, if any is missing: a C++
# compiler for the bridge, OpenVDB 10 (headers and library), the Boost headers it includes,
# and OpenVDB's tools (vdb_print, used by the tests as an independent reader).
set -euo pipefail
missing=()
command -v c++ >/dev/null 2>&1 || missing+=(g++)
[ -f /usr/include/openvdb/openvdb.h ] || missing+=(libopenvdb-dev)
[ -f /usr/include/boost/version.hpp ] || missing+=(libboost-dev)
command -v vdb_print >/dev/null 2>&1 || missing+=(libopenvdb-tools)
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing ${missing[*]}" >&2
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
fi
