#pragma once
// Errors of bad input (files, keys, command lines), and start-up steps abandoned for a stop.
// Thrown only by offline code (configuration, I/O, tools, start-up); the real-time path never
// throws.
#include <atomic>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace trocar {

/// Bad input: the message names the file, line and key (or field) at fault.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A long start-up step (a clip's render, a sequence's load) abandoned because a stop was
/// requested meanwhile: not a failure (trocard exits 0). what(): "<the step> abandoned".
class Cancelled : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A step's cancel flag is set (null: it has none). One relaxed load: cheap for every frame.
inline bool cancelRequested(const std::atomic<bool>* flag) {
  return flag && flag->load(std::memory_order_relaxed);
}

/// "file:line: key: message" with the parts that are known.
inline std::string where(const std::string& file, int line, const std::string& key = {}) {
  std::string s = file.empty() ? std::string("<input>") : file;
  if (line > 0) s += ":" + std::to_string(line);
  if (!key.empty()) s += ": " + key;
  return s;
}

/// A value as a message shows it: at most `max` bytes (then "…", cut at a UTF-8 boundary),
/// control bytes escaped, so a 2 MB value or a NUL byte neither floods the log nor breaks its
/// one line.
inline std::string echoValue(const std::string& s, size_t max = 80) {
  std::string out;
  size_t i = 0;
  for (; i < s.size() && out.size() < max; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7f) {
      char b[8];
      std::snprintf(b, sizeof(b), "\\x%02x", c);
      out += b;
    } else {
      out += static_cast<char>(c);
    }
  }
  if (i < s.size()) {
    while (!out.empty() && (static_cast<unsigned char>(out.back()) & 0xC0) == 0x80) out.pop_back();
    if (!out.empty() && static_cast<unsigned char>(out.back()) >= 0xC0) out.pop_back();
    out += "…";
  }
  return out;
}

}  // namespace trocar
