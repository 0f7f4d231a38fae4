#pragma once
// Errors of bad input (files, keys, command lines). Thrown only by offline code
// (configuration, I/O, tools); the real-time path never throws.
#include <stdexcept>
#include <string>

namespace trocar {

/// Bad input: the message names the file, line and key (or field) at fault.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// "file:line: key: message" with the parts that are known.
inline std::string where(const std::string& file, int line, const std::string& key = {}) {
  std::string s = file.empty() ? std::string("<input>") : file;
  if (line > 0) s += ":" + std::to_string(line);
  if (!key.empty()) s += ": " + key;
  return s;
}

}  // namespace trocar
