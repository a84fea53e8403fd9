// Regressions from fuzzing the spec loader (fuzz/, scripts/fuzz.sh) and hostile inputs replayed
// by hand. The contract for any bytes given as a spec file: parse_spec() returns or throws
// ccs::InputError whose message starts with "file:line:col: "; never another exception, never
// a crash, a sanitizer report or a hang. The two bugs found are fixed in
// toml_util::check_toml_text(), which parse_spec() runs before toml++:
//  * toml++ 3.3.0 (Debian 12) reaches __builtin_unreachable() in its whitespace test for the
//    code points U+00A1..U+0499, U+2C5E..U+3057 (but U+3000) and U+FB26..U+FEFE (UBSan
//    "execution reached an unreachable program point" in is_non_ascii_horizontal_whitespace;
//    fuzz_spec_loader found it within 9000 runs; toml++ issues #190/#295, fixed upstream by
//    PR #305);
//    A second run found the same UB behind a quote inside a bare value ("1'<U+0409>"): toml++
//    reads such a quote as a character of the value, not as the start of a string;
//  * keys nested tens of thousands of tables deep ("a.a.a..." or [a.a.a...]) overflowed the
//    stack inside toml++ (SIGSEGV in `synthesize --check` on a 1 MB file).
// These tests run in every build; under scripts/sanitize.sh they also run with ASan + UBSan
// (toml++ itself is then the uninstrumented shared library: the fuzz build compiles it in).
#include <catch2/catch.hpp>

#include <fmt/format.h>

#include <string>
#include <vector>

#include "plant_models/errors.h"
#include "specs/spec_file.h"
#include "specs/toml_util.h"

using namespace ccs;

namespace {

// Whether `message` starts with "f.toml:LINE:COL: ".
bool located(const std::string& message) {
  const std::string prefix = "f.toml:";
  if (message.rfind(prefix, 0) != 0) return false;
  std::size_t k = prefix.size();
  for (int field = 0; field < 2; ++field) {
    const std::size_t digits = k;
    while (k < message.size() && message[k] >= '0' && message[k] <= '9') ++k;
    if (k == digits || k >= message.size() || message[k] != ':') return false;
    ++k;
  }
  return k < message.size() && message[k] == ' ';
}

// parse_spec's outcome: "" when the text parsed, "input error: MESSAGE" for an InputError
// located at file:line:col, or what else happened.
std::string outcome(const std::string& text) {
  try {
    (void)parse_spec(text, "f.toml");
    return "";
  } catch (const InputError& e) {
    if (located(e.what())) return std::string("input error: ") + e.what();
    return std::string("InputError without file:line:col: ") + e.what();
  } catch (const std::exception& e) {
    return std::string("not an InputError: ") + e.what();
  } catch (...) {
    return "not a std::exception";
  }
}

bool parsed_or_located(const std::string& r) {
  return r.empty() || r.rfind("input error: ", 0) == 0;
}

std::string repeat(const std::string& s, std::size_t n) {
  std::string out;
  out.reserve(s.size() * n);
  for (std::size_t i = 0; i < n; ++i) out += s;
  return out;
}

std::string utf8(char32_t c) {
  std::string s;
  if (c < 0x80) {
    s += static_cast<char>(c);
  } else if (c < 0x800) {
    s += static_cast<char>(0xC0 | (c >> 6));
    s += static_cast<char>(0x80 | (c & 0x3F));
  } else if (c < 0x10000) {
    s += static_cast<char>(0xE0 | (c >> 12));
    s += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
    s += static_cast<char>(0x80 | (c & 0x3F));
  } else {
    s += static_cast<char>(0xF0 | (c >> 18));
    s += static_cast<char>(0x80 | ((c >> 12) & 0x3F));
    s += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
    s += static_cast<char>(0x80 | (c & 0x3F));
  }
  return s;
}

std::string replace(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  REQUIRE(pos != std::string::npos);
  return text.replace(pos, from.size(), to);
}

// A spec that reaches every kind of field: strings, booleans, integers-as-numbers, matrices
// (plant, gain, dynamic controller), diagonal and full LQR weights, name lists, every measure,
// [lp], [outputs] and [machine]. No [verification] (its schema is tested elsewhere).
const std::string kBase = R"(# comment
[design]
name = "two_mass"
servo_rate_hz = 5000.0
description = "fuzz base"

[plant]
kind = "state_space"
A = [[0, 0, 1, 0], [0, 0, 0, 1], [-1e4, 1e4, -5, 5], [2e4, -2e4, 10, -10]]
B_w = [[0], [0], [0], [2]]
B_u = [[0], [0], [1], [0]]
C_z = [[0, 1, 0, 0], [0, 0, 0, 0]]
D_zw = [[0], [0]]
D_zu = [[0], [1]]
C_y = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
D_yw = [[0], [0], [0], [0]]
D_yu = [[0], [0], [0], [0]]
w = ["f_load"]
u = ["f_motor"]
z = ["x_load", "f_motor"]
y = ["x1", "x2", "v1", "v2"]
z_units = ["m", "N"]

[[controllers]]
name = "lqr_diag"
lqr = { q = [1e4, 1e6, 1, 1], r = [1] }

[[controllers]]
name = "lqr_full"
lqr = { q = [[1e4, 0, 0, 0], [0, 1e6, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], r = [[1]] }

[[controllers]]
name = "static"
gain = [[-100, -1000, -20, -20]]

[[controllers]]
name = "dynamic"
state_space = { A = [[-100]], B = [[1, 0, 0, 0]], C = [[-10]], D = [[-100, -1000, -20, -20]] }

[[specs]]
name = "hinf"
measure = "hinf"
inputs = ["f_load"]
outputs = ["x_load"]
max = 6e-4
unit = "m/N"

[[specs]]
name = "h2"
measure = "h2"
inputs = ["f_load"]
outputs = ["x_load"]
max = 1e-2

[[specs]]
name = "step"
measure = "step_peak"
inputs = ["f_load"]
outputs = ["f_motor"]
max = 1.35
input_scale = [2]

[[specs]]
name = "p2p"
measure = "peak_to_peak"
inputs = ["f_load"]
outputs = ["x_load"]
max = 8e-4

[[specs]]
name = "robust"
measure = "robust"
inputs = ["f_load"]
effort_outputs = ["f_motor"]
error_outputs = ["x_load"]
delta_D = 0.1
delta_x = 0.2
max = 1

[lp]
objective = "max_margin"
tie_break = "leximin"

[outputs]
directory = "out/x"
figures = true

[machine]
m_link = 0.3
l_link = 0.15
gravity = 9.81
beta_min = 0.02
)";

// Offsets and lengths of the values of kBase: what follows '=' (up to the end of the line) and
// every scalar entry of an array (after '[' or ','), so that each can be replaced.
std::vector<std::pair<std::size_t, std::size_t>> value_tokens(const std::string& text) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  bool in_string = false, in_comment = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_comment) {
      in_comment = c != '\n';
      continue;
    }
    if (c == '"') in_string = !in_string;
    if (in_string) continue;
    if (c == '#') in_comment = true;
    if (c != '=' && c != '[' && c != ',') continue;
    std::size_t b = i + 1;
    while (b < text.size() && text[b] == ' ') ++b;
    if (b >= text.size() || text[b] == '[' || text[b] == '{' || text[b] == '\n') continue;
    std::size_t e = b;
    if (text[b] == '"') {
      e = text.find('"', b + 1) + 1;
    } else {
      while (e < text.size() && std::string(",]}\n ").find(text[e]) == std::string::npos) ++e;
    }
    if (e > b) out.emplace_back(b, e - b);
  }
  return out;
}

}  // namespace

TEST_CASE("fuzz regressions: the base spec parses") {
  REQUIRE(outcome(kBase).empty());
  CHECK(value_tokens(kBase).size() > 100);
}

TEST_CASE(
    "fuzz regressions: a non-ASCII character where toml++ tests for whitespace is a "
    "located syntax error, not undefined behaviour") {
  // fuzz_spec_loader crash-69be8c83 (UBSan: unreachable in is_non_ascii_horizontal_whitespace),
  // minimized: U+041D as an array entry.
  const std::string minimized = "a = [\xD0\x9D]\n";
  CHECK_THROWS_AS(parse_spec(minimized, "f.toml"), InputError);
  CHECK_THROWS_WITH(parse_spec(minimized, "f.toml"),
                    "f.toml:1:6: TOML syntax error: unexpected character U+041D outside a "
                    "string or comment");
  // The same at the other places toml++ asks: the top level (toml++ issue #295), after a value,
  // in a bare key, in a header, inside a value of the base spec; and a byte that is not UTF-8.
  for (const std::string& text :
       {std::string("\xCC\xAA"), std::string("\xC2\xA1"), std::string("a = 1 \xC2\xB5\n"),
        std::string("a.\xCE\xBB = 1\n"), std::string("[\xCE\xBB]\n"),
        std::string("a = 1\xE2\x80\x93\n"), std::string("a = \xFF\n"),
        replace(kBase, "max = 1.35", "max = 1.35\xC2\xA7"),
        replace(kBase, "r = [1]", "r = [1,\xD0\x9D]")}) {
    const std::string r = outcome(text);
    INFO(r);
    CHECK(r.rfind("input error: ", 0) == 0);
    CHECK(r.find("outside a string or comment") != std::string::npos);
  }
  // A byte-order mark is not refused.
  CHECK(outcome("\xEF\xBB\xBF" + kBase).empty());
}

TEST_CASE(
    "fuzz regressions: a quote inside a bare value opens no string: a non-ASCII character "
    "after it is a located syntax error") {
  // fuzz_spec_loader crash-1b9b3c37 (the same UBSan report, from toml++'s scan of a bare value
  // to its end), minimized: "a = 1'" then U+0409. toml++ scans on past quotes, '[', '{', '.'
  // and '=' inside a value, and past a blank after a date.
  CHECK_THROWS_WITH(parse_spec("a = 1'\xD0\x89", "f.toml"),
                    "f.toml:1:7: TOML syntax error: unexpected character U+0409 outside a "
                    "string or comment");
  for (const std::string& text :
       {std::string("kind =1980-05-27g'axa_degT\xD0\x89o:1\n"), std::string("a = 1.\"\xCE\xBB\"\n"),
        std::string("a = 1=\"\xCE\xBB\"\n"), std::string("a = 1[\"\xCE\xBB\"]\n"),
        std::string("a = true\xCE\xBB\n"), std::string("a = \"x\"\xCE\xBB\n"),
        std::string("d = 1980-05-27 \xCE\xBB\n"), std::string("x = [1, 2'\xCE\xBB']\n"),
        std::string("x = {a = 1\"\xCE\xBB\"}\n"), std::string("a\"\xCE\xBB\" = 1\n"),
        replace(kBase, "max = 1.35", "max = 1.35'\xC2\xA7'")}) {
    const std::string r = outcome(text);
    INFO(r);
    CHECK(r.find("outside a string or comment") != std::string::npos);
  }
  // Where a value or a key segment starts, a quote does open a string, however it is spaced.
  for (const std::string& text :
       {std::string("s = '\xCE\xBB'\n"), std::string("s=\"\xCE\xBB\"\n"),
        std::string("s = [ \"\xCE\xBB\" ,'\xCE\xBB',\n # c\n\"\xCE\xBB\"]\n"),
        std::string("s = {a = '\xCE\xBB', b.\"\xCE\xBB\" = \"\xCE\xBB\"}\n"),
        std::string("\"\xCE\xBB\" . '\xCE\xBB' = 1\n"), std::string("[ \"\xCE\xBB\" . x ]\n"),
        std::string("[[\"\xCE\xBB\"]]\n"),
        std::string("d = 1979-05-27 07:32:00Z\ns = \"\xCE\xBB\"\n")}) {
    const std::string r = outcome(text);
    INFO(text << ": " << r);
    CHECK(r.find("unknown key") != std::string::npos);
  }
}

TEST_CASE(
    "fuzz regressions: a non-ASCII character after a backslash and blanks in a multi-line "
    "string is refused located, not undefined behaviour") {
  // fuzz_spec_check crash-1a909cfa (UBSan in is_non_ascii_horizontal_whitespace, called by
  // toml++'s consume_leading_whitespace after a backslash and blanks), minimized: a backslash,
  // two spaces, then U+0422 inside """...""".
  const std::string crash =
      "#A  plm_ffnot\ngyro = \"\"\"f\\\\\\\n\\\\\\  \xD0"
      "\xA2"
      " on\n\\\\\\\\\\aad\"]\n";
  const std::string r = outcome(crash);
  INFO(r);
  CHECK(r.find("f.toml:3:6:") != std::string::npos);
  CHECK(r.find("U+0422") != std::string::npos);
  CHECK(outcome("s = \"\"\"a\\  \xD0\xA2\"\"\"\n").find("f.toml:1:12: U+0422") !=
        std::string::npos);
  // Non-ASCII whitespace toml++ can test (U+3000) goes on to toml++, which refuses it there
  // itself (only spaces and tabs may follow the backslash), located.
  const std::string ws = outcome("s = \"\"\"a\\ \xE3\x80\x80\n  b\"\"\"\n");
  INFO(ws);
  CHECK(ws.find("f.toml:1:11: TOML syntax error") != std::string::npos);
}

TEST_CASE(
    "fuzz regressions: a non-ASCII character after a backslash in a multi-line string "
    "is a located syntax error") {
  // toml++ asks whether the escaped character is whitespace (a line-ending backslash) first.
  CHECK_THROWS_WITH(parse_spec("s = \"\"\"\\\xCE\xBB\"\"\"\n", "f.toml"),
                    "f.toml:1:9: TOML syntax error: unexpected character U+03BB after '\\' in a "
                    "string");
}

TEST_CASE(
    "fuzz regressions: after a line-ending backslash, a code point toml++ cannot test "
    "is refused, naming the unicode escape to use instead") {
  // toml++ issue #190: valid TOML that toml++ 3.3.0 reads through undefined behaviour.
  const std::string text =
      replace(kBase, "description = \"fuzz base\"", "description = \"\"\"\\\n  \xC2\xA7 1\"\"\"");
  CHECK_THROWS_WITH(parse_spec(text, "f.toml"),
                    Catch::StartsWith("f.toml:6:3: U+00A7 as the first character after a "
                                      "line-ending backslash") &&
                        Catch::Contains("write it as \\u00A7"));
  // The escape parses to the same text; code points toml++ can test pass unchanged.
  CHECK(parse_spec(replace(kBase, "description = \"fuzz base\"",
                           "description = \"\"\"\\\n  \\u00A7 1\"\"\""),
                   "f.toml")
            .description == "\xC2\xA7 1");
  CHECK(parse_spec(replace(kBase, "description = \"fuzz base\"",
                           "description = \"\"\"\\\n\xE4\xB8\x80 \xE2\x80\x93\"\"\""),
                   "f.toml")
            .description == "\xE4\xB8\x80 \xE2\x80\x93");
  // A no-break space is whitespace to toml++ and skipped, the next character is tested too.
  CHECK_THROWS_WITH(parse_spec(replace(kBase, "description = \"fuzz base\"",
                                       "description = \"\"\"\\\n\xC2\xA0\xCE\xBB\"\"\""),
                               "f.toml"),
                    Catch::Contains("U+03BB as the first character"));
}

TEST_CASE(
    "fuzz regressions: every BMP code point outside a string, after a line-ending "
    "backslash, and inside strings and comments, is read or refused located") {
  // Every code point of the three 1018-code-point blocks of toml++'s whitespace table (0, 11
  // and 63, from U+00A0) that end in its unreachable branch, every 16th elsewhere (toml++
  // answers there without reaching it).
  const auto in_blocks = [](char32_t c) {
    return (c >= 0x80 && c <= 0x499) || (c >= 0x2C5E && c <= 0x3057) ||
           (c >= 0xFB26 && c <= 0xFFFF);
  };
  std::size_t refused_after_backslash = 0;
  for (char32_t c = 0x80; c <= 0xFFFF; ++c) {
    if ((c >= 0xD800 && c <= 0xDFFF) || (!in_blocks(c) && c % 16 != 0)) continue;
    const std::string cp = utf8(c);
    INFO("U+" << std::hex << static_cast<unsigned>(c));
    // Outside strings (a value, a key), TOML allows no non-ASCII character: always refused
    // (U+FEFF first in the file is a byte-order mark, skipped).
    std::string r = outcome("a = " + cp + "\n");
    REQUIRE(r.find("outside a string or comment") != std::string::npos);
    r = outcome("a = 1\n" + cp + "b = 1\n");
    REQUIRE(r.find("outside a string or comment") != std::string::npos);
    // After a line-ending backslash: toml++ reads it (then "s" is an unknown key) or the
    // character is refused by name.
    r = outcome("s = \"\"\"\\\n" + cp + "\"\"\"\n");
    if (r.find("after a line-ending backslash") != std::string::npos) {
      ++refused_after_backslash;
    } else {
      INFO(r);
      REQUIRE(r.find("unknown key") != std::string::npos);
    }
    // In strings and comments it is text: toml++ reads it.
    for (const std::string& text :
         {"s = \"" + cp + "\"\n", "s = '" + cp + "'\n", "s = \"\"\"" + cp + "\"\"\"\n",
          "s = '''" + cp + "'''\n", "# " + cp + "\n", "\"" + cp + "\" = 1\n"}) {
      r = outcome(text);
      if (r.find("unknown key") == std::string::npos) {
        // toml++'s own refusals of some code points in strings (e.g. U+FFFE is not a
        // scalar value it takes); a located InputError either way.
        REQUIRE(r.rfind("input error: ", 0) == 0);
        REQUIRE(r.find("after a line-ending backslash") == std::string::npos);
      }
    }
  }
  // Exactly those toml++ 3.3.0 cannot test: U+00A1..U+0499 (Latin-1, Latin Extended, IPA,
  // Greek, Cyrillic: 1017), U+2C5E..U+3057 but U+3000 (1017) and U+FB26..U+FEFE (985).
  CHECK(refused_after_backslash == 3019);
}

TEST_CASE(
    "fuzz regressions: keys nested deeper than kMaxTomlDepth tables are a located "
    "InputError, not a stack overflow") {
  using toml_util::kMaxTomlDepth;
  const auto dotted = [](std::size_t n) { return fmt::format("a{}", repeat(".a", n - 1)); };
  // At the limit toml++ reads the file (and the unknown key is refused); one more is refused
  // before toml++ sees it, at the '=' or ']' that ends the key.
  CHECK(outcome(dotted(kMaxTomlDepth) + " = 1\n").find("unknown key") != std::string::npos);
  CHECK_THROWS_WITH(
      parse_spec(dotted(kMaxTomlDepth + 1) + " = 1\n", "f.toml"),
      Catch::StartsWith("f.toml:1:" + std::to_string(2 * kMaxTomlDepth + 3) + ": keys nested " +
                        std::to_string(kMaxTomlDepth + 1) + " tables deep"));
  // Headers, dotted keys below a header and inline tables count together.
  const std::string half = dotted(kMaxTomlDepth / 2 + 1);
  for (const std::string& text :
       {"[" + dotted(kMaxTomlDepth + 1) + "]\n", "[[" + dotted(kMaxTomlDepth + 1) + "]]\n",
        "[" + half + "]\n" + half + " = 1\n", "x = {" + half + " = {" + half + " = 1}}\n",
        "x = [{" + half + " = [[{" + half + " = 1}]]}]\n",
        "x = " + repeat("{a = ", kMaxTomlDepth) + "1" + repeat("}", kMaxTomlDepth) + "\n",
        // after empty inline tables and arrays, nested values and multi-line arrays
        "x = {}\ny = [{ }, [], {a = [[1], {}]}, [\n{}, # ]\n]]\n" + dotted(kMaxTomlDepth + 1) +
            " = 1\n"}) {
    const std::string r = outcome(text);
    INFO(text.substr(0, 60) << ": " << r);
    CHECK(r.find("tables deep") != std::string::npos);
  }
  // The hostile sizes: 500 000 levels (1 MB) as dotted keys, headers and inline dotted keys,
  // which crashed `synthesize --check` with SIGSEGV.
  for (const std::string& text :
       {dotted(500000) + " = 1\n", "[" + dotted(500000) + "]\n",
        "x = {" + dotted(500000) + " = 1}\n", "[design]\n" + dotted(500000) + " = 1\n"}) {
    const std::string r = outcome(text);
    INFO(r.substr(0, 200));
    CHECK(r.find("tables deep") != std::string::npos);
  }
  // Dots in strings, floats and dates are no key segments; long flat files are fine.
  CHECK(outcome("\"" + repeat("a.", 1000) + "\" = 1.5\nb = [" + repeat("1.5, ", 1000) +
                "1.5]\nc = 1979-05-27T07:32:00.999\n")
            .find("unknown key") != std::string::npos);
  CHECK(outcome(repeat("[[a]]\n", 20000)).find("unknown key") != std::string::npos);
}

TEST_CASE("fuzz regressions: deeply nested arrays and inline tables are located InputErrors") {
  for (std::size_t n : {255u, 256u, 300u, 20000u}) {
    for (const std::string& text : {"a = " + repeat("[", n) + repeat("]", n) + "\n",
                                    "a = " + repeat("[", n) + "\n", "a = " + repeat("{b = ", n),
                                    "a = " + repeat("[{b = ", n) + "1" + repeat("}]", n) + "\n"}) {
      const std::string r = outcome(text);
      INFO(n << ": " << text.substr(0, 40) << ": " << r.substr(0, 200));
      CHECK(r.rfind("input error: ", 0) == 0);
    }
  }
}

TEST_CASE("fuzz regressions: NUL bytes anywhere are located InputErrors") {
  const std::string nul(1, '\0');
  for (const std::string& text :
       {nul, nul + kBase, kBase + nul, replace(kBase, "\"two_mass\"", "\"two" + nul + "mass\""),
        replace(kBase, "# comment", "# com" + nul + "ment"), replace(kBase, "m_link", "m_l" + nul),
        replace(kBase, "\"fuzz base\"", "\"\"\"a" + nul + "b\"\"\""),
        replace(kBase, "\"fuzz base\"", "'a" + nul + "b'"), replace(kBase, "5000.0", "50" + nul)}) {
    const std::string r = outcome(text);
    INFO(r);
    CHECK(r.rfind("input error: ", 0) == 0);
  }
}

TEST_CASE("fuzz regressions: huge arrays in every list field are located InputErrors") {
  const std::string zeros = repeat("0, ", 30000) + "0";
  const std::string names = repeat("\"n\", ", 30000) + "\"n\"";
  for (const auto& [from, to] : std::vector<std::pair<std::string, std::string>>{
           {"r = [1]", "r = [" + zeros + "]"},
           {"q = [1e4, 1e6, 1, 1]", "q = [" + zeros + "]"},
           {"input_scale = [2]", "input_scale = [" + zeros + "]"},
           {"B_w = [[0], [0], [0], [2]]", "B_w = [[" + zeros + "]]"},
           {"B_w = [[0], [0], [0], [2]]", "B_w = [" + repeat("[0], ", 30000) + "[0]]"},
           {"gain = [[-100, -1000, -20, -20]]", "gain = [[" + zeros + "]]"},
           {"w = [\"f_load\"]", "w = [" + names + "]"},
           {"inputs = [\"f_load\"]", "inputs = [" + names + "]"},
           {"z_units = [\"m\", \"N\"]", "z_units = [" + names + "]"},
           {"max = 1.35", "max = [" + zeros + "]"}}) {
    const std::string r = outcome(replace(kBase, from, to));
    INFO(from << ": " << r.substr(0, 300));
    CHECK(r.rfind("input error: ", 0) == 0);
  }
}

TEST_CASE(
    "fuzz regressions: extreme numbers and non-numbers in every field parse or are "
    "located InputErrors") {
  // Every value of the base spec (strings, booleans, numbers, matrix entries) replaced by each
  // literal: overflow, underflow, signed zero, NaN and infinities, and the wrong types.
  const std::vector<std::string> literals = {"1e308",  "-1e308", "1.7976931348623157e308",
                                             "1e-308", "5e-324", "-0",
                                             "-0.0",   "+0.0",   "nan",
                                             "-nan",   "+nan",   "inf",
                                             "-inf",   "+inf",   "1e400",
                                             "0",      "\"1\"",  "true",
                                             "[]",     "{}",     "[nan]",
                                             "[[inf]]"};
  const auto tokens = value_tokens(kBase);
  REQUIRE(tokens.size() > 100);
  std::size_t parsed = 0, refused = 0;
  for (const auto& [pos, len] : tokens) {
    for (const std::string& lit : literals) {
      const std::string r = outcome(std::string(kBase).replace(pos, len, lit));
      INFO("'" << kBase.substr(pos, len) << "' at offset " << pos << " -> " << lit << ": " << r);
      REQUIRE(parsed_or_located(r));
      ++(r.empty() ? parsed : refused);
    }
  }
  CHECK(refused > parsed);
  // Non-finite numbers are refused wherever a number is read.
  CHECK_THROWS_WITH(parse_spec(replace(kBase, "max = 1.35", "max = nan"), "f.toml"),
                    Catch::StartsWith("f.toml:") && Catch::Contains("specs[2].max"));
  CHECK_THROWS_WITH(parse_spec(replace(kBase, "[-1e4, 1e4", "[-inf, 1e4"), "f.toml"),
                    Catch::StartsWith("f.toml:") && Catch::Contains("plant.A"));
}
