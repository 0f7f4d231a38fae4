#pragma once
// Temporary directories for tests: pid-named under testing::TempDir(), empty at the start (a
// shared /tmp may hold one from a long-gone run with the same pid), and removed when the test
// program exits with every test passed (a failure keeps them to look at). CI machines share
// /tmp between runs: one run of the live tests left 215 MB there.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <mutex>
#include <string>
#include <vector>

namespace trocar::test {

class TempDirs {
 public:
  static std::filesystem::path make(const std::string& prefix) {
    TempDirs& t = instance();
    const std::lock_guard<std::mutex> lock(t.mutex_);
    const auto d = std::filesystem::path(testing::TempDir()) /
                   (prefix + "_" + std::to_string(getpid()) + "_" + std::to_string(t.dirs_.size()));
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    t.dirs_.push_back(d);
    return d;
  }

 private:
  static TempDirs& instance() {
    static TempDirs t;
    return t;
  }
  ~TempDirs() {
    // gtest's UnitTest is never destroyed: safe to ask after main() returned.
    if (!testing::UnitTest::GetInstance()->Passed()) return;
    std::error_code ec;
    for (const auto& d : dirs_) std::filesystem::remove_all(d, ec);
  }
  std::mutex mutex_;
  std::vector<std::filesystem::path> dirs_;
};

}  // namespace trocar::test
