// fmt's compiled part, built once into ccs_fmt from Debian's own headers (format-inl.h), in
// place of libfmt.so: the programs then load no C++ shared library and link the C++ runtime
// statically (CMakeLists.txt, ccs_static_runtime_programs), which saves its loading at every
// start (issue 8). Header-only fmt (FMT_HEADER_ONLY) would do the same but costs about 3.5 s of
// compile time in each of the ~100 files that include fmt.
//
// The explicit instantiations are those format.h declares `extern template` or leaves to the
// library for fmt 9: a newer fmt is caught here rather than as a link error.
#include <fmt/format-inl.h>

#if FMT_VERSION / 10000 != 9
#error "fmt_impl.cpp instantiates the compiled part of fmt 9: compare with src/format.cc"
#endif

FMT_BEGIN_NAMESPACE
namespace detail {

template FMT_API auto dragonbox::to_decimal(float x) noexcept -> dragonbox::decimal_fp<float>;
template FMT_API auto dragonbox::to_decimal(double x) noexcept -> dragonbox::decimal_fp<double>;

#ifndef FMT_STATIC_THOUSANDS_SEPARATOR
template FMT_API locale_ref::locale_ref(const std::locale& loc);
template FMT_API auto locale_ref::get<std::locale>() const -> std::locale;
#endif

template FMT_API auto thousands_sep_impl(locale_ref) -> thousands_sep_result<char>;
template FMT_API auto decimal_point_impl(locale_ref) -> char;
template FMT_API void buffer<char>::append(const char*, const char*);
template FMT_API void vformat_to(buffer<char>&, string_view,
                                 basic_format_args<FMT_BUFFER_CONTEXT(char)>, locale_ref);

template FMT_API auto thousands_sep_impl(locale_ref) -> thousands_sep_result<wchar_t>;
template FMT_API auto decimal_point_impl(locale_ref) -> wchar_t;
template FMT_API void buffer<wchar_t>::append(const wchar_t*, const wchar_t*);

}  // namespace detail
FMT_END_NAMESPACE
