#pragma once
// Progress with an ETA for long commands, on stderr, only when stderr is a terminal and the
// user did not ask for --quiet (so pipes and logs stay clean).
#include <chrono>
#include <cstdint>
#include <string>

namespace trocar {

class Progress {
 public:
  Progress(std::string label, int64_t total, bool quiet);
  ~Progress();
  void update(int64_t done);
  void finish();
  bool enabled() const { return enabled_; }

 private:
  std::string label_;
  int64_t total_;
  bool enabled_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace trocar
