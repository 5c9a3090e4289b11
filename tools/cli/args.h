// Strict command-line parsing for the osmi tools: every flag must be declared, values are
// range-checked, and each failure is one line naming the flag (spec §16).
#pragma once
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace osmi::cli {

class ArgError : public std::exception {
 public:
  explicit ArgError(std::string m) : msg_(std::move(m)) {}
  const char* what() const noexcept override { return msg_.c_str(); }

 private:
  std::string msg_;
};

class Args {
 public:
  // value_flags take one value ("--reg 0.01" or "--reg=0.01"); switch_flags take none.
  Args(const std::vector<std::string>& argv, const std::set<std::string>& value_flags,
       const std::set<std::string>& switch_flags);

  bool has(const std::string& flag) const;
  std::string str(const std::string& flag) const;  // required
  std::optional<std::string> opt(const std::string& flag) const;
  double number(const std::string& flag, double def, double lo, double hi) const;
  long integer(const std::string& flag, long def, long lo, long hi) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::set<std::string> switches_;
  std::vector<std::string> positional_;
};

// Parses "X,Y,Z" as exactly three finite numbers.
std::vector<double> parse_triple(const std::string& flag, const std::string& text);

}  // namespace osmi::cli
