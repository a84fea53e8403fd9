// The project's _gfortran_concat_string (plant_models/fortran_strings.cpp), which replaces the
// Fortran runtime's in the executables, against the runtime's own: libgfortran.so.5, opened here
// and asked for its definition (dlsym on its handle finds the library's, not this executable's).

#include <dlfcn.h>

#include <catch2/catch.hpp>
#include <cstddef>
#include <string>

extern "C" void _gfortran_concat_string(std::size_t destlen, char* dest, std::size_t len1,
                                        const char* s1, std::size_t len2, const char* s2);

namespace {
using Concat = void (*)(std::size_t, char*, std::size_t, const char*, std::size_t, const char*);
}

TEST_CASE(
    "_gfortran_concat_string fills, truncates and blank-pads exactly as libgfortran's, on every "
    "length combination up to 12") {
  void* lib = ::dlopen("libgfortran.so.5", RTLD_NOW | RTLD_LOCAL);
  REQUIRE(lib != nullptr);
  const auto reference = reinterpret_cast<Concat>(::dlsym(lib, "_gfortran_concat_string"));
  REQUIRE(reference != nullptr);
  REQUIRE(reference != &_gfortran_concat_string);  // two definitions are compared, not one
  const std::string a = "ABCDEFGHIJKL", b = "mnopqrstuvwx";
  long compared = 0;
  for (std::size_t destlen = 0; destlen <= 12; ++destlen)
    for (std::size_t len1 = 0; len1 <= 12; ++len1)
      for (std::size_t len2 = 0; len2 <= 12; ++len2) {
        // Guards past destlen catch a write beyond the destination.
        std::string ours(destlen + 4, '#'), theirs(destlen + 4, '#');
        _gfortran_concat_string(destlen, ours.data(), len1, a.data(), len2, b.data());
        reference(destlen, theirs.data(), len1, a.data(), len2, b.data());
        INFO("destlen " << destlen << ", len1 " << len1 << ", len2 " << len2);
        REQUIRE(ours == theirs);
        REQUIRE(ours.substr(destlen) == "####");
        ++compared;
      }
  CHECK(compared == 13 * 13 * 13);
  // The blank padding itself, not only agreement: "AB" // "m" into 5 characters.
  std::string d(5, '#');
  _gfortran_concat_string(5, d.data(), 2, a.data(), 1, b.data());
  CHECK(d == "ABm  ");
  ::dlclose(lib);
}
