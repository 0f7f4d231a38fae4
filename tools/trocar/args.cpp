#include "tools/trocar/args.h"

#include <algorithm>
#include <charconv>

#include "core/util/error.h"

namespace trocar::cli {

Args::Args(int argc, char** argv, int first, const std::vector<std::string>& options,
           const std::vector<std::string>& flags, const std::vector<std::string>& repeatable) {
  auto in = [](const std::vector<std::string>& v, const std::string& s) {
    return std::find(v.begin(), v.end(), s) != v.end();
  };
  for (int i = first; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) != 0 || a == "--") {
      positional_.push_back(a);
      continue;
    }
    std::string name = a.substr(2), value;
    const auto eq = name.find('=');
    const bool inline_value = eq != std::string::npos;
    if (inline_value) value = name.substr(eq + 1), name = name.substr(0, eq);
    if (in(flags, name)) {
      if (inline_value) throw InputError("--" + name + " takes no value");
      values_.emplace(name, "1");
    } else if (in(options, name) || in(repeatable, name)) {
      if (!inline_value) {
        if (i + 1 >= argc) throw InputError("--" + name + " needs a value");
        value = argv[++i];
      }
      if (!in(repeatable, name) && values_.count(name)) {
        throw InputError("--" + name + " given twice");
      }
      values_.emplace(name, value);
    } else {
      throw InputError("unknown option --" + name);
    }
  }
}

std::string Args::get(const std::string& name, const std::string& fallback) const {
  auto it = values_.find(name);
  return it == values_.end() ? fallback : it->second;
}

std::vector<std::string> Args::all(const std::string& name) const {
  std::vector<std::string> out;
  auto [a, b] = values_.equal_range(name);
  for (auto it = a; it != b; ++it) out.push_back(it->second);
  return out;
}

double Args::number(const std::string& name, double fallback) const {
  if (!has(name)) return fallback;
  const std::string s = get(name);
  double v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) {
    throw InputError("--" + name + ": '" + s + "' is not a number");
  }
  return v;
}

long long Args::integer(const std::string& name, long long fallback) const {
  if (!has(name)) return fallback;
  const std::string s = get(name);
  long long v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size()) {
    throw InputError("--" + name + ": '" + s + "' is not an integer");
  }
  return v;
}

std::vector<std::string> scenarioOverrides(const Args& a) {
  std::vector<std::string> o;
  if (a.has("seconds")) o.push_back("duration_s=" + a.get("seconds"));
  if (a.has("rate")) o.push_back("camera.rate_hz=" + a.get("rate"));
  if (a.has("seed")) o.push_back("seed=" + a.get("seed"));
  if (a.has("resolution")) {
    const std::string r = a.get("resolution");
    const auto x = r.find('x');
    if (x == std::string::npos) throw InputError("--resolution: expected WxH, got '" + r + "'");
    o.push_back("camera.width=" + r.substr(0, x));
    o.push_back("camera.height=" + r.substr(x + 1));
  }
  for (const std::string& s : a.all("set")) o.push_back(s);
  return o;
}

}  // namespace trocar::cli
