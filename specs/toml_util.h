#pragma once
// Reading typed values out of a parsed TOML document with errors that a user can act on:
// every error names the file, the line:column and the full key path, e.g.
//   examples/mmt.toml:12:7: specs[2].max: expected a finite number >= 0, found -1
// Only specs/ sources include this header (toml++ is heavy to compile).

#include <Eigen/Core>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

#include <toml++/toml.h>

#include "plant_models/errors.h"

namespace ccs::toml_util {

/// Refuses, before toml++ sees them, the inputs on which toml++ 3.3.0 (Debian 12) reaches
/// undefined behaviour: its whitespace test is_non_ascii_horizontal_whitespace() runs into
/// __builtin_unreachable() for the 3019 code points U+00A1..U+0499, U+2C5E..U+3057 (but U+3000)
/// and U+FB26..U+FEFE (toml++ issues #190 and #295, fixed upstream by PR #305). toml++ asks that
/// question only (a) of characters outside strings and comments, where TOML allows no non-ASCII
/// character anyway, (b) of the character after a '\' in a multi-line basic string, which is an
/// invalid escape when it is not ASCII, and (c) of the first character after a line-ending
/// backslash in a multi-line basic string, which is valid TOML. So (a) and (b) refuse any non-ASCII
/// character and (c) only the code points that reach the bug (with a hint to write them as \uXXXX).
/// A quote opens a string only where a key segment or a value starts: inside a bare value toml++
/// reads a quote as one more character of the value and scans on to a ',', ']', '}', '#' or blank
/// (past a blank after a date), asking of each whether it is whitespace. The scan stops at the
/// first construct that toml++ rejects by itself (a line break in a single-line string, a backslash
/// that does not end its line), since toml++ reads no further than its first error. It also follows
/// the nesting of tables through the key syntax ([a.b] headers, dotted keys, inline tables) and
/// refuses keys more than kMaxTomlDepth tables deep: toml++ and the loaders walk the tree
/// recursively, so a 1 MB file of "a.a.a..." overflowed the stack (SIGSEGV). Throws InputError
/// "file:line:col: ..." (col counted in code points).
inline constexpr std::size_t kMaxTomlDepth = 128;
void check_toml_text(std::string_view text, const std::string& file);

/// Where a value sits: the file it came from and its key path ("plant.m_eff", "specs[2].max").
struct Where {
  std::string file;
  std::string key_path;
  [[nodiscard]] Where child(std::string_view key) const;
  [[nodiscard]] Where index(std::size_t i) const;
};

/// Throws InputError "file:line:col: key.path: message" (line:col from `node` if it has one).
[[noreturn]] void fail(const toml::node* node, const Where& where, const std::string& message);

/// Throws InputError naming the first key of `table` that is not in `allowed`, with the
/// closest allowed key as a suggestion ("did you mean 'max'?").
void check_known_keys(const toml::table& table, const Where& where,
                      std::initializer_list<std::string_view> allowed);

/// The table `key` of `parent`; throws if it is missing (when `required`) or not a table.
/// Returns nullptr when optional and absent.
const toml::table* get_table(const toml::table& parent, std::string_view key, const Where& where,
                             bool required);

/// A required (or defaulted) finite number; integers are accepted (see as_double()).
/// get_positive* and get_nonnegative check > 0 and >= 0 with a message naming the key.
double get_double(const toml::table& parent, std::string_view key, const Where& where);
double get_double_or(const toml::table& parent, std::string_view key, const Where& where,
                     double fallback);
double get_positive(const toml::table& parent, std::string_view key, const Where& where);
double get_positive_or(const toml::table& parent, std::string_view key, const Where& where,
                       double fallback);
double get_nonnegative(const toml::table& parent, std::string_view key, const Where& where);

std::string get_string(const toml::table& parent, std::string_view key, const Where& where);
std::string get_string_or(const toml::table& parent, std::string_view key, const Where& where,
                          std::string fallback);
bool get_bool_or(const toml::table& parent, std::string_view key, const Where& where,
                 bool fallback);
/// An integer (int64; a float such as 1.0 or 1e3 is refused, so a count is never rounded).
long long get_integer_or(const toml::table& parent, std::string_view key, const Where& where,
                         long long fallback);

/// A finite number held in `node` (integer or float). An integer is rounded to the nearest
/// double, exactly so for |n| <= 2^53 and with relative error <= 2^-53 above (as a float literal
/// with the same digits would be); integers beyond int64 are TOML syntax errors already.
double as_double(const toml::node& node, const Where& where);

/// A list of finite numbers.
Eigen::VectorXd as_vector(const toml::node& node, const Where& where);

/// A matrix written as an array of rows of numbers, all rows of equal length. A `rows` or
/// `cols` of -1 means "any"; otherwise the size is checked with a message like
/// "expected a 3 x 6 matrix but found 3 x 5".
Eigen::MatrixXd as_matrix(const toml::node& node, const Where& where, Eigen::Index rows = -1,
                          Eigen::Index cols = -1);

/// A list of strings.
std::vector<std::string> as_string_list(const toml::node& node, const Where& where);

}  // namespace ccs::toml_util
