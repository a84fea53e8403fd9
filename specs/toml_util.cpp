#include "specs/toml_util.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace ccs::toml_util {

namespace {

std::string location(const toml::node* node, const std::string& file) {
  if (node && node->source().begin) {
    return fmt::format("{}:{}:{}", file, node->source().begin.line, node->source().begin.column);
  }
  return file;
}

std::string type_name(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table:
      return "a table";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a number";
    case toml::node_type::boolean:
      return "a boolean";
    default:
      return "a date/time";
  }
}

// Levenshtein distance, for "did you mean" suggestions on misspelt keys.
std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      cur[j] =
          std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1] ? 1u : 0u)});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

const toml::node* require(const toml::table& parent, std::string_view key, const Where& where) {
  const toml::node* node = parent.get(key);
  if (!node) fail(&parent, where.child(key), "required key is missing");
  return node;
}

}  // namespace

Where Where::child(std::string_view key) const {
  return Where{file, key_path.empty() ? std::string(key) : key_path + "." + std::string(key)};
}

Where Where::index(std::size_t i) const { return Where{file, fmt::format("{}[{}]", key_path, i)}; }

void fail(const toml::node* node, const Where& where, const std::string& message) {
  throw InputError(fmt::format("{}: {}: {}", location(node, where.file),
                               where.key_path.empty() ? "(top level)" : where.key_path, message));
}

void check_known_keys(const toml::table& table, const Where& where,
                      std::initializer_list<std::string_view> allowed) {
  for (auto&& [key, value] : table) {
    const std::string_view k = key.str();
    if (std::find(allowed.begin(), allowed.end(), k) != allowed.end()) continue;
    std::string_view best;
    std::size_t best_d = 3;  // only suggest near misses
    for (auto a : allowed) {
      const auto d = edit_distance(k, a);
      if (d < best_d) best_d = d, best = a;
    }
    std::string known;
    for (auto a : allowed) known += (known.empty() ? "" : ", ") + std::string(a);
    fail(&value, where.child(k),
         best.empty() ? fmt::format("unknown key (allowed here: {})", known)
                      : fmt::format("unknown key; did you mean '{}'?", best));
  }
}

const toml::table* get_table(const toml::table& parent, std::string_view key, const Where& where,
                             bool required) {
  const toml::node* node = parent.get(key);
  if (!node) {
    if (required) fail(&parent, where.child(key), "required table is missing");
    return nullptr;
  }
  if (!node->is_table())
    fail(node, where.child(key), fmt::format("expected a table, found {}", type_name(*node)));
  return node->as_table();
}

double as_double(const toml::node& node, const Where& where) {
  double v = 0.0;
  if (const auto* f = node.as_floating_point()) {
    v = f->get();
  } else if (const auto* i = node.as_integer()) {
    // Not node.value<double>(): toml++ returns an empty optional for an integer above 2^53 in
    // magnitude (it will not round). We do round, to nearest (ties to even), so 2^53 + 1 reads
    // as 2^53: an integer literal means the same number as a float literal with the same
    // digits, and those are rounded to a double too (relative error <= 2^-53, far below any
    // tolerance here). Refusing would make `max = 9007199254740993` an error while
    // `max = 9007199254740993.0` is accepted. Integers beyond int64 never get here: toml++
    // reports them as syntax errors with their line:col.
    v = static_cast<double>(i->get());
  } else {
    fail(&node, where, fmt::format("expected a number, found {}", type_name(node)));
  }
  if (!std::isfinite(v)) fail(&node, where, fmt::format("expected a finite number, found {}", v));
  return v;
}

double get_double(const toml::table& parent, std::string_view key, const Where& where) {
  return as_double(*require(parent, key, where), where.child(key));
}

double get_double_or(const toml::table& parent, std::string_view key, const Where& where,
                     double fallback) {
  const toml::node* node = parent.get(key);
  return node ? as_double(*node, where.child(key)) : fallback;
}

double get_positive(const toml::table& parent, std::string_view key, const Where& where) {
  const double v = get_double(parent, key, where);
  if (!(v > 0.0)) fail(parent.get(key), where.child(key), fmt::format("must be > 0, found {}", v));
  return v;
}

double get_positive_or(const toml::table& parent, std::string_view key, const Where& where,
                       double fallback) {
  return parent.get(key) ? get_positive(parent, key, where) : fallback;
}

double get_nonnegative(const toml::table& parent, std::string_view key, const Where& where) {
  const double v = get_double(parent, key, where);
  if (v < 0.0) fail(parent.get(key), where.child(key), fmt::format("must be >= 0, found {}", v));
  return v;
}

std::string get_string(const toml::table& parent, std::string_view key, const Where& where) {
  const toml::node* node = require(parent, key, where);
  if (!node->is_string())
    fail(node, where.child(key), fmt::format("expected a string, found {}", type_name(*node)));
  return std::string(node->as_string()->get());
}

std::string get_string_or(const toml::table& parent, std::string_view key, const Where& where,
                          std::string fallback) {
  return parent.get(key) ? get_string(parent, key, where) : fallback;
}

bool get_bool_or(const toml::table& parent, std::string_view key, const Where& where,
                 bool fallback) {
  const toml::node* node = parent.get(key);
  if (!node) return fallback;
  if (!node->is_boolean())
    fail(node, where.child(key), fmt::format("expected true or false, found {}", type_name(*node)));
  return node->as_boolean()->get();
}

long long get_integer_or(const toml::table& parent, std::string_view key, const Where& where,
                         long long fallback) {
  const toml::node* node = parent.get(key);
  if (!node) return fallback;
  if (!node->is_integer())
    fail(node, where.child(key), fmt::format("expected an integer, found {}", type_name(*node)));
  return node->as_integer()->get();  // int64: toml++ refuses larger integers when parsing
}

Eigen::VectorXd as_vector(const toml::node& node, const Where& where) {
  const toml::array* arr = node.as_array();
  if (!arr)
    fail(&node, where, fmt::format("expected a list of numbers, found {}", type_name(node)));
  Eigen::VectorXd v(static_cast<Eigen::Index>(arr->size()));
  for (std::size_t i = 0; i < arr->size(); ++i)
    v(static_cast<Eigen::Index>(i)) = as_double(*arr->get(i), where.index(i));
  return v;
}

Eigen::MatrixXd as_matrix(const toml::node& node, const Where& where, Eigen::Index rows,
                          Eigen::Index cols) {
  const toml::array* arr = node.as_array();
  if (!arr)
    fail(&node, where,
         fmt::format("expected a matrix (a list of rows), found {}", type_name(node)));
  const auto r = static_cast<Eigen::Index>(arr->size());
  Eigen::Index c = -1;
  std::vector<Eigen::VectorXd> row_values;
  for (std::size_t i = 0; i < arr->size(); ++i) {
    const toml::node& row = *arr->get(i);
    if (!row.is_array())
      fail(&row, where.index(i),
           fmt::format("expected a row (a list of numbers), found {}", type_name(row)));
    row_values.push_back(as_vector(row, where.index(i)));
    if (c < 0) c = row_values.back().size();
    if (row_values.back().size() != c)
      fail(&row, where.index(i),
           fmt::format("row has {} entries but row 0 has {}", row_values.back().size(), c));
  }
  if (c < 0) c = 0;
  if ((rows >= 0 && r != rows) || (cols >= 0 && c != cols)) {
    fail(&node, where,
         fmt::format("expected a {} x {} matrix but found {} x {}",
                     rows >= 0 ? std::to_string(rows) : std::string("n"),
                     cols >= 0 ? std::to_string(cols) : std::string("m"), r, c));
  }
  Eigen::MatrixXd m(r, c);
  for (Eigen::Index i = 0; i < r; ++i)
    m.row(i) = row_values[static_cast<std::size_t>(i)].transpose();
  return m;
}

std::vector<std::string> as_string_list(const toml::node& node, const Where& where) {
  const toml::array* arr = node.as_array();
  if (!arr)
    fail(&node, where, fmt::format("expected a list of strings, found {}", type_name(node)));
  std::vector<std::string> out;
  for (std::size_t i = 0; i < arr->size(); ++i) {
    const toml::node& item = *arr->get(i);
    if (!item.is_string())
      fail(&item, where.index(i), fmt::format("expected a string, found {}", type_name(item)));
    out.emplace_back(item.as_string()->get());
  }
  return out;
}

}  // namespace ccs::toml_util
