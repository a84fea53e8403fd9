#pragma once
// Progress of a long run: progress(fraction in [0, 1], what) is called between steps of work
// (evaluations of a search, runs of a verification), from the calling thread. An empty
// function reports nothing.

#include <functional>
#include <string>

namespace ccs {

using ProgressFn = std::function<void(double fraction, const std::string& what)>;

}  // namespace ccs
