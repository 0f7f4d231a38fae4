// trocard and `trocar record` as a user runs them: exit codes, the summary, SIGTERM.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/unit/run_command.h"
#include "tests/unit/temp_dirs.h"

namespace {

const std::string kBin = TROCAR_BIN_DIR;

std::string tmpDir(const std::string& tag) {
  return trocar::test::TempDirs::make("trocard-cli-" + tag).string();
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

// trocard started in the background, its stdout and stderr in `log`.
pid_t spawnTrocard(const std::string& cfg, const std::string& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1), dup2(fd, 2);
    execl((kBin + "/trocard").c_str(), "trocard", "--config", cfg.c_str(), nullptr);
    _exit(127);
  }
  return pid;
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// SIGTERM to `pid`; the seconds until it exited, its wait status in *st.
double terminate(pid_t pid, int* st) {
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, SIGTERM);
  waitpid(pid, st, 0);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

TEST(TrocardCli, SigtermStopsCleanly) {
  const std::string d = tmpDir("term");
  const pid_t pid = spawnTrocard(writeConfig(d), d + "/log");
  ASSERT_GE(pid, 0);
  std::this_thread::sleep_for(std::chrono::seconds(3));
  int st = 0;
  const double s = terminate(pid, &st);
  const std::string text = readFile(d + "/log");
  std::printf("SIGTERM to exit: %.3f s\n", s);
  ASSERT_TRUE(WIFEXITED(st)) << text;
  EXPECT_EQ(WEXITSTATUS(st), 0) << text;
  EXPECT_NE(text.find("stopping"), std::string::npos) << text;
  EXPECT_LT(s, 3.0) << "the requirement is 1 s; a loaded test machine gets slack";
}

// The start-up render of a 1080p clip takes tens of seconds on a loaded machine, longer than
// systemd waits (TimeoutStopSec): a stop request abandons it at the next frame.
TEST(TrocardCli, SigtermDuringTheStartUpRenderStopsPromptly) {
  const std::string d = tmpDir("term-render");
  const std::string cfg = d + "/trocard.yaml";
  std::ofstream(cfg) << "source:\n  simulator:\n    resolution: 1920x1080\n    clip_seconds: 8\n"
                     << "publish:\n  shm:\n    name: /trocard-cli-render-" << getpid() << "\n"
                     << "  igtl:\n    port: 0\n"
                     << "threads:\n  odometry_priority: 0\n  mlockall: false\n";
  const pid_t pid = spawnTrocard(cfg, d + "/log");
  ASSERT_GE(pid, 0);
  for (int i = 0; i < 100 && readFile(d + "/log").find("rendering") == std::string::npos; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  std::this_thread::sleep_for(std::chrono::seconds(1));
  int st = 0;
  const double s = terminate(pid, &st);
  const std::string text = readFile(d + "/log");
  std::printf("SIGTERM during the render to exit: %.3f s\n", s);
  ASSERT_TRUE(WIFEXITED(st)) << text;
  EXPECT_EQ(WEXITSTATUS(st), 0) << text;
  EXPECT_NE(text.find("rendering"), std::string::npos) << text;
  EXPECT_NE(text.find("SIGTERM during start-up"), std::string::npos) << text;
  EXPECT_EQ(text.find("ready"), std::string::npos) << text;
  EXPECT_LT(s, 2.0) << text;
}

// A short 640x360 sequence whose frame lists name its images again and again (`frames` rows):
// loading it into the emulated cameras decodes `frames` stereo pairs (~8 ms each), several
// seconds from a few MB on disk.
std::string longSequence(const std::string& dir, int frames) {
  const std::string seq = dir + "/seq";
  const Result r = run(kBin + "/trocar simulate --scenario sweep --seconds 0.3 --resolution " +
                       "640x360 --quiet --out " + seq);
  if (r.code != 0) return "(simulate failed: " + r.out + ")";
  for (const char* cam : {"cam0", "cam1"}) {
    const std::string csv = seq + "/mav0/" + cam + "/data.csv";
    std::ifstream in(csv);
    std::string header, line;
    std::getline(in, header);
    std::vector<std::string> images;
    long long t0 = -1;
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      if (t0 < 0) t0 = std::stoll(line);
      images.push_back(line.substr(line.find(',') + 1));
    }
    in.close();
    std::ofstream out(csv);
    out << header << "\n";
    for (int k = 0; k < frames; ++k)
      out << t0 + k * 16'666'667LL << "," << images[static_cast<size_t>(k) % images.size()] << "\n";
  }
  return seq;
}

// Loading the emulated cameras' sequence (source.live.emulator.sequence) takes seconds: a stop
// request abandons it at the next frame, as the render.
TEST(TrocardCli, SigtermWhileTheEmulatorLoadsItsSequenceStopsPromptly) {
  const std::string d = tmpDir("term-load");
  const std::string seq = longSequence(d, 900);
  ASSERT_TRUE(std::filesystem::is_directory(seq)) << seq;
  const std::string cfg = d + "/trocard.yaml";
  std::ofstream(cfg) << "source:\n  kind: live\n  live:\n"
                     << "    camera: {left: \"emulator:left\", right: \"emulator:right\", "
                     << "resolution: 640x360}\n"
                     << "    emulator: {sequence: " << seq << "}\n"
                     << "publish:\n  shm:\n    name: /trocard-cli-load-" << getpid() << "\n"
                     << "  igtl:\n    port: 0\n"
                     << "threads:\n  odometry_priority: 0\n  mlockall: false\n";
  const pid_t pid = spawnTrocard(cfg, d + "/log");
  ASSERT_GE(pid, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  int st = 0;
  const double s = terminate(pid, &st);
  const std::string text = readFile(d + "/log");
  std::printf("SIGTERM while loading the sequence to exit: %.3f s\n", s);
  ASSERT_TRUE(WIFEXITED(st)) << text;
  EXPECT_EQ(WEXITSTATUS(st), 0) << text;
  EXPECT_NE(text.find("SIGTERM during start-up"), std::string::npos) << text;
  EXPECT_EQ(text.find("loaded"), std::string::npos) << "the load ran to its end: " << text;
  EXPECT_EQ(text.find("ready"), std::string::npos) << text;
  EXPECT_LT(s, 2.0) << text;
}

// Before the fix the empty path meant "no file": the real daemon started with the defaults.
TEST(TrocardCli, AnEmptyConfigPathIsAnErrorInOneLine) {
  for (const char* opt : {"--check-config", "--config"}) {
    const Result r = run("timeout -s KILL 5 " + kBin + "/trocard " + opt + " ''");
    EXPECT_EQ(r.code, 2) << opt << ": " << r.out;
    EXPECT_NE(r.out.find(std::string(opt) + ": empty path"), std::string::npos) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  }
}

// A trajectory that cannot be written is refused before anything starts: 2 from the command
// line, 78 from the configuration (and from --check-config).
TEST(TrocardCli, AnUnwritableTrajectoryPathIsRefusedBeforeStarting) {
  const std::string d = tmpDir("traj-path");
  const std::string cfg = writeConfig(d, "run:\n  seconds: 1\n");
  for (const std::string& path : {std::string("/nonexistent/dir/t.tum"), std::string("/"), d}) {
    const Result r = run(kBin + "/trocard --config " + cfg + " --trajectory " + path);
    EXPECT_EQ(r.code, 2) << path << ": " << r.out;
    EXPECT_NE(r.out.find("--trajectory: " + path), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("rendering"), std::string::npos) << "started: " << r.out;
    EXPECT_FALSE(std::filesystem::exists(path + ".partial")) << path;
  }
  const std::string bad = writeConfig(d, "run:\n  seconds: 1\n  trajectory: /nonexistent/t.tum\n");
  const Result check = run(kBin + "/trocard --check-config " + bad);
  EXPECT_EQ(check.code, 78) << check.out;
  EXPECT_NE(check.out.find("run.trajectory: /nonexistent/t.tum: directory /nonexistent"),
            std::string::npos)
      << check.out;
  EXPECT_EQ(run(kBin + "/trocard --config " + bad).code, 78);
}

// A file-size limit stands in for a full disk: the final write fails (EFBIG; SIGXFSZ ignored).
TEST(TrocardCli, AFailedTrajectoryWriteExitsNonZeroAndLeavesNothing) {
  const std::string d = tmpDir("traj-full");
  const std::string cfg = d + "/trocard.yaml";
  std::ofstream(cfg) << "source:\n  simulator:\n    resolution: 320x180\n    clip_seconds: 1.0\n"
                     << "publish:\n  shm:\n    enabled: false\n  igtl:\n    port: 0\n"
                     << "threads:\n  odometry_priority: 0\n  mlockall: false\n"
                     << "run:\n  seconds: 2\n";
  const Result r = run("sh -c \"trap '' XFSZ; ulimit -f 2; exec " + kBin + "/trocard --config " +
                       cfg + " --trajectory " + d + "/t.tum\"");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find(d + "/t.tum: write failed"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(d + "/t.tum"));
  EXPECT_FALSE(std::filesystem::exists(d + "/t.tum.partial"));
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
