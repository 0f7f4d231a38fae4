#pragma once
// A small command-line parser for trocar's subcommands: --key value, --key=value, flags,
// repeatable options and positionals; unknown options are errors (exit 2).
#include <map>
#include <string>
#include <vector>

namespace trocar::cli {

class Args {
 public:
  /// `options`: names taking a value; `flags`: names without one; `repeatable`: may repeat.
  Args(int argc, char** argv, int first, const std::vector<std::string>& options,
       const std::vector<std::string>& flags, const std::vector<std::string>& repeatable = {});

  bool has(const std::string& name) const { return values_.count(name) > 0; }
  std::string get(const std::string& name, const std::string& fallback = "") const;
  std::vector<std::string> all(const std::string& name) const;
  double number(const std::string& name, double fallback) const;
  long long integer(const std::string& name, long long fallback) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::multimap<std::string, std::string> values_;
  std::vector<std::string> positional_;
};

/// Scenario overrides ("key=value") from the shortcut options --seconds, --rate, --seed,
/// --resolution WxH and every --set, in that order (those given).
std::vector<std::string> scenarioOverrides(const Args& a);

}  // namespace trocar::cli
