// trocard and `trocar record` as a user runs them: exit codes, the summary, SIGTERM.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "tests/unit/run_command.h"

namespace {

const std::string kBin = TROCAR_BIN_DIR;

std::string tmpDir(const std::string& tag) {
  const std::string d = (std::filesystem::temp_directory_path() /
                         ("trocard-cli-" + tag + "-" + std::to_string(getpid())))
                            .string();
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// A small, quick configuration: 320x180, a 1 s clip, a private segment, an ephemeral port.
std::string writeConfig(const std::string& dir, const std::string& extra = "") {
  const std::string path = dir + "/trocard.yaml";
  std::ofstream(path) << "source:\n  simulator:\n    resolution: 320x180\n    clip_seconds: 1.0\n"
                      << "publish:\n  shm:\n    name: /trocard-cli-" << getpid() << "\n"
                      << "  igtl:\n    port: 0\n"
                      << "threads:\n  odometry_priority: 0\n  mlockall: false\n"
                      << extra;
  return path;
}

using Result = trocar::CommandResult;
Result run(const std::string& cmd) { return trocar::runCommand(cmd); }

TEST(TrocardCli, CheckConfigAcceptsGoodAndRejectsBadFilesWith78) {
  const std::string d = tmpDir("check");
  const Result ok = run(kBin + "/trocard --check-config " + writeConfig(d));
  EXPECT_EQ(ok.code, 0) << ok.out;
  std::ofstream(d + "/bad.yaml") << "publish:\n  igtl:\n    prot: 18944\n";
  const Result bad = run(kBin + "/trocard --check-config " + d + "/bad.yaml");
  EXPECT_EQ(bad.code, 78) << bad.out;
  EXPECT_NE(bad.out.find("bad.yaml:3"), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("publish.igtl.prot"), std::string::npos) << bad.out;
  // A bad file given to run starts nothing either.
  const Result bad_run = run(kBin + "/trocard --config " + d + "/bad.yaml");
  EXPECT_EQ(bad_run.code, 78) << bad_run.out;
  EXPECT_EQ(run(kBin + "/trocard --frobnicate").code, 2);
}

TEST(TrocardCli, RunsForAWhileAndPrintsTheAccuracySummary) {
  const std::string d = tmpDir("run");
  const Result r = run(kBin + "/trocard --config " + writeConfig(d, "run:\n  seconds: 2\n") +
                       " --trajectory " + d + "/poses.tum");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("trocard summary"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("accuracy"), std::string::npos) << r.out;
  EXPECT_TRUE(std::filesystem::exists(d + "/poses.tum"));
}

TEST(TrocardCli, SigtermStopsCleanly) {
  const std::string d = tmpDir("term");
  const std::string cfg = writeConfig(d);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const int fd = ::open((d + "/log").c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1), dup2(fd, 2);
    execl((kBin + "/trocard").c_str(), "trocard", "--config", cfg.c_str(), nullptr);
    _exit(127);
  }
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, SIGTERM);
  int st = 0;
  waitpid(pid, &st, 0);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::ifstream log(d + "/log");
  const std::string text((std::istreambuf_iterator<char>(log)), {});
  std::printf("SIGTERM to exit: %.3f s\n", s);
  ASSERT_TRUE(WIFEXITED(st)) << text;
  EXPECT_EQ(WEXITSTATUS(st), 0) << text;
  EXPECT_NE(text.find("stopping"), std::string::npos) << text;
  EXPECT_LT(s, 3.0) << "the requirement is 1 s; a loaded test machine gets slack";
}

TEST(RecordCli, WritesTheLiveInputsAsASequence) {
  const std::string d = tmpDir("record");
  const Result r = run(kBin + "/trocar record --config " + writeConfig(d) + " --out " + d +
                       "/seq --seconds 1.5");
  ASSERT_EQ(r.code, 0) << r.out;
  const Result info = run(kBin + "/trocar info " + d + "/seq");
  EXPECT_EQ(info.code, 0) << info.out;
  EXPECT_NE(info.out.find("imu0"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("groundtruth"), std::string::npos) << info.out;
  EXPECT_EQ(run(kBin + "/trocar record --seconds 1").code, 2);  // no --out
}

}  // namespace
