#pragma once
// The bytes of a shipped example spec (examples/NAME), for tests that edit it before parsing.
// An unreadable file is a test failure, not an empty spec.

#include <catch2/catch.hpp>

#include <fstream>
#include <sstream>
#include <string>

namespace ccs_test {

inline std::string example_text(const std::string& name) {
  std::ifstream in(std::string(CCS_SOURCE_DIR) + "/examples/" + name, std::ios::binary);
  REQUIRE(in.good());
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace ccs_test
