#pragma once
// The project's exception types. Bad input and numerical failure are exceptions; legitimate
// outcomes (an infeasible LP, an unmet spec, a pose near a singularity) are results with a
// status. The CLI maps InputError -> exit 2, NumericalError and InternalError -> exit 3.

#include <stdexcept>
#include <string>

namespace ccs {

/// Bad input: a spec file, an argument or a matrix of the wrong shape. The message names
/// the file, the line:column and the key path where they are known.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A numerical method failed or its result did not pass its own check (residual,
/// stability, convergence). The message names the function and the check.
class NumericalError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A bug of the calling code that a library detected, not a property of the input or of the
/// numbers: an illegal argument to a BLAS, LAPACK or SLICOT routine (plant_models/
/// lapack_errors.cpp). Not a NumericalError, nor a std::runtime_error, so that no fallback that
/// catches those (another strategy tried, a note in the report) takes it for a numerical outcome.
class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

}  // namespace ccs
