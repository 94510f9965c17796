#!/bin/sh
# Install the Debian packages the build needs, but only those that are missing.
# Called by `make`; a fresh machine needs nothing by hand. Optional parts
# follow the make flags, passed in the environment: HYPRE (default 1) and
# PETSC (default 0): `PETSC=1 sh scripts/deps.sh`.
set -eu

missing=""
need_pc() {   # need_pc PKGCONFIG-NAME DEBIAN-PACKAGE
    if ! command -v pkg-config >/dev/null 2>&1 || ! pkg-config --exists "$1"; then
        missing="$missing $2"
    fi
}
need_file() { # need_file PATH DEBIAN-PACKAGE
    [ -e "$1" ] || missing="$missing $2"
}

command -v pkg-config >/dev/null 2>&1 || missing="$missing pkg-config"
need_pc libzmq libzmq3-dev
need_pc libcjson libcjson-dev
need_pc check check
need_pc openblas libopenblas-dev
need_file /usr/include/suitesparse/umfpack.h libsuitesparse-dev
need_pc cairo libcairo2-dev
# Debian's CGNS has no pkg-config file: the header, then -lcgns (HDF5 inside).
need_file /usr/include/cgnslib.h libcgns-dev
# cgnscheck (tests/test_cgns validates every file it writes) is in cgns-convert.
need_file /usr/bin/cgnscheck cgns-convert
# hypre (GMRES + BoomerAMG inside Newton; pulls in OpenMPI): skip with HYPRE=0.
[ "${HYPRE:-1}" = 0 ] || need_file /usr/include/hypre/HYPRE.h libhypre-dev
# PETSc (the distributed backend, with OpenMPI's mpirun): only with PETSC=1
# (`make PETSC=1`, `make test-petsc`); a default build never pulls it in.
if [ "${PETSC:-0}" = 1 ]; then
    need_pc petsc petsc-dev
    need_file /usr/bin/mpirun openmpi-bin
fi
# bin/esg-occt (cad/): OpenCASCADE 7.6's headers and toolkits (foundation:
# TKernel/TKMath; modeling data: TKG2d/TKG3d/TKGeomBase/TKBRep; modeling
# algorithms: TKGeomAlgo/TKTopAlgo/TKShHealing; data exchange: TKSTEP*,
# TKIGES, TKXSBase), a C++ compiler, and occt-misc's sample models
# (/usr/share/opencascade/data: wing.brep, step/, iges/) for tests and demo.
command -v g++ >/dev/null 2>&1 || missing="$missing g++"
need_file /usr/include/opencascade/Standard.hxx libocct-foundation-dev
need_file /usr/include/opencascade/BRep_Tool.hxx libocct-modeling-data-dev
need_file /usr/include/opencascade/BRepBuilderAPI_Sewing.hxx libocct-modeling-algorithms-dev
need_file /usr/include/opencascade/STEPControl_Reader.hxx libocct-data-exchange-dev
need_file /usr/share/opencascade/data/occ/wing.brep occt-misc
# bench/bench_cad.sh compares with Gmsh's transfinite mesh: only with GMSH=1.
if [ "${GMSH:-0}" = 1 ]; then
    need_file /usr/lib/python3/dist-packages/gmsh.py python3-gmsh
fi
# tests/test_python runs client/python/esg_engine.py with Debian's python3
# (not a python3 on PATH, which may be pyenv's) and its pyzmq.
need_file /usr/bin/python3 python3
need_file /usr/lib/python3/dist-packages/zmq/__init__.py python3-zmq
# The Python client package (client/python/esg, its tests in make test) uses
# numpy; the grid files are read back by h5py, VTK's readers and meshio.
need_file /usr/lib/python3/dist-packages/numpy/__init__.py python3-numpy
need_file /usr/lib/python3/dist-packages/h5py/__init__.py python3-h5py
need_file /usr/lib/python3/dist-packages/vtkmodules/__init__.py python3-vtk9
need_file /usr/lib/python3/dist-packages/meshio/__init__.py python3-meshio

[ -z "$missing" ] && exit 0

echo "deps: installing$missing" >&2
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get install -y $missing || { $SUDO apt-get update && $SUDO apt-get install -y $missing; }
