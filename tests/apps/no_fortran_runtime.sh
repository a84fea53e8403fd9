#!/usr/bin/env bash
# Usage: no_fortran_runtime.sh NM BINARY. Fails unless BINARY's symbol table can be read (it
# names main) and imports no printf hook and links no Fortran runtime internal
# (plant_models/fortran_strings.cpp says why).
set -euo pipefail
nm_tool=$1 binary=$2
syms=$("$nm_tool" "$binary")
if ! grep -q ' T main$' <<<"$syms"; then
  echo "no symbol table to check in $binary (stripped?)" >&2
  exit 1
fi
if grep -E 'register_printf|_gfortrani_|quadmath' <<<"$syms"; then
  echo "$binary links the Fortran runtime or registers a printf hook (symbols above)" >&2
  exit 1
fi
echo "$binary: no printf hook, no Fortran runtime internal"
