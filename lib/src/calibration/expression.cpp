#include "granevo/calibration/expression.hpp"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <optional>

#include "granevo/error.hpp"

namespace granevo::calibration {

namespace {

// A recursive-descent parser that evaluates while it parses; with `variables` null it only
// collects names (syntax check).
class Parser {
public:
  Parser(const std::string& text, const Variables* variables, const std::string& where)
      : s_(text), vars_(variables), where_(where) {}

  double parse() {
    const double v = expression();
    skip();
    if (i_ != s_.size()) fail("unexpected '" + std::string(1, s_[i_]) + "'");
    return v;
  }
  std::vector<std::string> names;

private:
  const std::string& s_;
  const Variables* vars_;
  const std::string& where_;
  std::size_t i_ = 0;

  [[noreturn]] void fail(const std::string& message) const {
    throw InputError(where_ + ": expression '" + s_ + "': " + message + " (at character " + std::to_string(i_ + 1) + ")");
  }
  void skip() {
    while (i_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
  }
  bool accept(char c) {
    skip();
    if (i_ < s_.size() && s_[i_] == c) {
      ++i_;
      return true;
    }
    return false;
  }
  double expression() {
    double v = term();
    while (true) {
      if (accept('+')) v += term();
      else if (accept('-')) v -= term();
      else return v;
    }
  }
  double term() {
    double v = unary();
    while (true) {
      if (accept('*')) v *= unary();
      else if (accept('/')) v /= unary();
      else return v;
    }
  }
  double unary() {
    if (accept('-')) return -unary();
    if (accept('+')) return unary();
    return power();
  }
  double power() {
    const double base = primary();
    if (accept('^')) return std::pow(base, unary());  // right-associative: 2^3^2 = 2^9
    return base;
  }
  static bool name_start(char c) { return std::isalpha(static_cast<unsigned char>(c)) != 0; }
  static bool name_char(char c) { return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_' || c == '.'; }

  double primary() {
    skip();
    if (i_ >= s_.size()) fail("ends too early");
    const char c = s_[i_];
    if (c == '(') {
      ++i_;
      const double v = expression();
      if (!accept(')')) fail("missing ')'");
      return v;
    }
    if (std::isdigit(static_cast<unsigned char>(c)) || c == '.') {
      const char* begin = s_.c_str() + i_;
      char* end = nullptr;
      const double v = std::strtod(begin, &end);
      if (end == begin) fail("bad number");
      i_ += static_cast<std::size_t>(end - begin);
      return v;
    }
    if (!name_start(c)) fail("unexpected '" + std::string(1, c) + "'");
    const std::size_t start = i_;
    while (i_ < s_.size() && name_char(s_[i_])) ++i_;
    const std::string name = s_.substr(start, i_ - start);
    if (accept('(')) return name == "value_or" ? value_or() : call(name);
    if (name == "pi") return M_PI;
    names.push_back(name);
    if (!vars_) return 1.0;
    const auto it = vars_->find(name);
    if (it == vars_->end()) fail("unknown name '" + name + "'");
    return it->second;
  }
  // value_or(NAME, FALLBACK): NAME's value if it is defined, else FALLBACK. NAME is optional by
  // design, so it is not listed among the names an expression needs.
  double value_or() {
    skip();
    const std::size_t start = i_;
    if (i_ >= s_.size() || !name_start(s_[i_])) fail("value_or takes a name first: value_or(NAME, FALLBACK)");
    while (i_ < s_.size() && name_char(s_[i_])) ++i_;
    const std::string name = s_.substr(start, i_ - start);
    if (!accept(',')) fail("value_or takes two arguments: value_or(NAME, FALLBACK)");
    const double fallback = expression();
    if (!accept(')')) fail("missing ')' after the arguments of value_or");
    if (!vars_) return 1.0;
    const auto it = vars_->find(name);
    return it == vars_->end() ? fallback : it->second;
  }
  double call(const std::string& name) {
    std::vector<double> args;
    if (!accept(')')) {
      do args.push_back(expression());
      while (accept(','));
      if (!accept(')')) fail("missing ')' after the arguments of " + name);
    }
    auto need = [&](std::size_t n) {
      if (args.size() != n) fail(name + " takes " + std::to_string(n) + (n == 1 ? " argument" : " arguments"));
    };
    if (name == "sqrt") return need(1), std::sqrt(args[0]);
    if (name == "cbrt") return need(1), std::cbrt(args[0]);
    if (name == "exp") return need(1), std::exp(args[0]);
    if (name == "log") return need(1), std::log(args[0]);
    if (name == "abs") return need(1), std::abs(args[0]);
    if (name == "cos") return need(1), std::cos(args[0]);
    if (name == "sin") return need(1), std::sin(args[0]);
    if (name == "tan") return need(1), std::tan(args[0]);
    if (name == "round") return need(1), std::round(args[0]);
    if (name == "floor") return need(1), std::floor(args[0]);
    if (name == "ceil") return need(1), std::ceil(args[0]);
    if (name == "pow") return need(2), std::pow(args[0], args[1]);
    if (name == "min" || name == "max") {
      if (args.empty()) fail(name + " needs at least one argument");
      double v = args[0];
      for (double a : args) v = name == "min" ? std::min(v, a) : std::max(v, a);
      return v;
    }
    fail("unknown function '" + name + "' (known: sqrt, cbrt, exp, log, abs, cos, sin, tan (radians), round, floor, ceil, pow, min, max, value_or)");
  }
};

}  // namespace

double evaluate_expression(const std::string& text, const Variables& variables, const std::string& where) {
  Parser p(text, &variables, where);
  const double v = p.parse();
  if (!std::isfinite(v)) throw InputError(where, "expression '" + text + "' is not a finite number", to_message(v));
  return v;
}

std::vector<std::string> expression_names(const std::string& text, const std::string& where) {
  Parser p(text, nullptr, where);
  (void)p.parse();
  return p.names;
}

}  // namespace granevo::calibration
