#include "cli/args.h"

#include <cerrno>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <sstream>

namespace osmi::cli {
namespace {

// strtod/strtol skip leading white space and strtod reads hex ("0x10" = 16): neither is a plain
// decimal number, so both are refused rather than silently read.
bool plain_number_text(const std::string& text) {
  return !text.empty() && !std::isspace(static_cast<unsigned char>(text[0])) &&
         text.find_first_of("xX") == std::string::npos;
}

double parse_double(const std::string& flag, const std::string& text) {
  if (text.empty()) throw ArgError(flag + ": expected a number, got an empty string");
  if (!plain_number_text(text)) throw ArgError(flag + ": expected a finite decimal number, got '" + text + "'");
  char* end = nullptr;
  errno = 0;
  double v = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || errno == ERANGE || !std::isfinite(v))
    throw ArgError(flag + ": expected a finite number, got '" + text + "'");
  return v;
}

std::string fmt(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

}  // namespace

Args::Args(const std::vector<std::string>& argv, const std::set<std::string>& value_flags,
           const std::set<std::string>& switch_flags) {
  for (size_t i = 0; i < argv.size(); ++i) {
    const std::string& a = argv[i];
    if (a.rfind("--", 0) != 0 || a.size() == 2) {
      positional_.push_back(a);
      continue;
    }
    std::string name = a, value;
    bool inline_value = false;
    if (size_t eq = a.find('='); eq != std::string::npos) {
      name = a.substr(0, eq);
      value = a.substr(eq + 1);
      inline_value = true;
    }
    if (value_flags.count(name)) {
      if (!inline_value) {
        if (i + 1 >= argv.size()) throw ArgError(name + ": missing value");
        value = argv[++i];
      }
      if (values_.count(name)) throw ArgError(name + ": given more than once");
      values_[name] = value;
    } else if (switch_flags.count(name)) {
      if (inline_value) throw ArgError(name + ": takes no value");
      switches_.insert(name);
    } else {
      throw ArgError("unknown flag " + name);
    }
  }
}

bool Args::has(const std::string& f) const { return values_.count(f) || switches_.count(f); }

std::string Args::str(const std::string& f) const {
  auto it = values_.find(f);
  if (it == values_.end()) throw ArgError(f + " is required");
  return it->second;
}

std::optional<std::string> Args::opt(const std::string& f) const {
  auto it = values_.find(f);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

double Args::number(const std::string& f, double def, double lo, double hi) const {
  auto it = values_.find(f);
  if (it == values_.end()) return def;
  double v = parse_double(f, it->second);
  if (v < lo || v > hi)
    throw ArgError(f + ": " + it->second + " is out of range [" + fmt(lo) + ", " + fmt(hi) + "]");
  return v;
}

long Args::integer(const std::string& f, long def, long lo, long hi) const {
  auto it = values_.find(f);
  if (it == values_.end()) return def;
  const std::string& t = it->second;
  char* end = nullptr;
  errno = 0;
  long v = std::strtol(t.c_str(), &end, 10);
  if (!plain_number_text(t) || end != t.c_str() + t.size() || errno == ERANGE)
    throw ArgError(f + ": expected an integer, got '" + t + "'");
  if (v < lo || v > hi)
    throw ArgError(f + ": " + t + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return v;
}

std::vector<double> parse_triple(const std::string& flag, const std::string& text) {
  std::vector<double> out;
  size_t p = 0;
  while (true) {
    size_t c = text.find(',', p);
    std::string part = text.substr(p, c == std::string::npos ? std::string::npos : c - p);
    // "1, 2, 3" is a natural way to write a triple: blanks around each number are allowed here.
    const size_t first = part.find_first_not_of(" \t"), last = part.find_last_not_of(" \t");
    part = first == std::string::npos ? std::string() : part.substr(first, last - first + 1);
    try {
      out.push_back(parse_double(flag, part));
    } catch (const ArgError&) {
      throw ArgError(flag + ": expected three numbers X,Y,Z, got '" + text + "'");
    }
    if (c == std::string::npos) break;
    p = c + 1;
  }
  if (out.size() != 3) throw ArgError(flag + ": expected three numbers X,Y,Z, got '" + text + "'");
  return out;
}

}  // namespace osmi::cli
