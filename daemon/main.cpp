// trocard: the real-time tracking daemon (see daemon/daemon.h and docs/daemon.md).
//   trocard [--config FILE] [--seconds S] [--trajectory FILE]   run
//   trocard --check-config FILE                                  validate, start nothing
// Exit codes: 0 clean stop (also when asked to stop while starting), 1 runtime failure (also:
// the trajectory could not be written at exit), 2 usage, 78 configuration error (EX_CONFIG).
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/sinks/systemd_sink.h>
#include <spdlog/spdlog.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>

#include "core/odometry/odometry.h"
#include "core/rt/clock.h"
#include "core/util/error.h"
#include "daemon/config.h"
#include "daemon/daemon.h"
#include "daemon/realtime.h"
#include "daemon/simulator_source.h"

namespace {

using namespace trocar;

constexpr int kExitConfig = 78;

const char* kUsage =
    "usage: trocard [--config FILE] [--seconds S] [--trajectory FILE]\n"
    "       trocard --check-config FILE\n"
    "Runs the tracking daemon: sources -> real-time odometry -> shared memory, UDP and\n"
    "OpenIGTLink. Without --config: the built-in defaults (the live simulator).\n"
    "Signals: SIGTERM/SIGINT stop cleanly, SIGHUP reloads the configuration file.\n";

void setupLogging() {
  // Under systemd stderr goes to the journal anyway, but the journal sink keeps priorities.
  if (std::getenv("JOURNAL_STREAM") || std::getenv("INVOCATION_ID")) {
    spdlog::set_default_logger(std::make_shared<spdlog::logger>(
        "trocard", std::make_shared<spdlog::sinks::systemd_sink_mt>("trocard")));
  } else {
    spdlog::set_default_logger(spdlog::stderr_color_mt("trocard"));
  }
}

void printSummary(const Daemon& d) {
  const DaemonStats s = d.stats();
  const DaemonAccuracy a = d.accuracy();
  std::printf("trocard summary\n");
  std::printf("  run            %.1f s, %llu frames delivered, %llu processed (%.1f Hz)\n",
              s.seconds, static_cast<unsigned long long>(s.frames_delivered),
              static_cast<unsigned long long>(s.frames_processed),
              s.seconds > 0 ? s.frames_processed / s.seconds : 0.0);
  std::printf("  drops          frames: ring %llu, no slot %llu; samples %llu; keyframes %llu\n",
              static_cast<unsigned long long>(s.frames_dropped_ring),
              static_cast<unsigned long long>(s.frames_no_slot),
              static_cast<unsigned long long>(s.sensors_dropped),
              static_cast<unsigned long long>(s.keyframes_dropped));
  std::printf(
      "  status         initialising %llu, tracking %llu, degraded %llu, lost %llu\n",
      static_cast<unsigned long long>(s.status[0]), static_cast<unsigned long long>(s.status[1]),
      static_cast<unsigned long long>(s.status[2]), static_cast<unsigned long long>(s.status[3]));
  std::printf(
      "  latency        frame stamp -> pose in shared memory: p50 %.2f, p99 %.2f, max %.2f ms\n",
      s.latency_median_ms, s.latency_p99_ms, s.latency_max_ms);
  std::printf(
      "  odometry step  track(): p50 %.2f, p99 %.2f, max %.2f ms; before it (delivery, "
      "queue, gyro wait): p50 %.2f, p99 %.2f ms\n",
      s.step_median_ms, s.step_p99_ms, s.step_max_ms, s.before_step_median_ms,
      s.before_step_p99_ms);
  if (s.eyes_on_helper + s.eyes_taken_back > 0)
    std::printf(
        "  eye helper     %llu right-eye jobs on the helper, %llu taken back (it was late)\n",
        static_cast<unsigned long long>(s.eyes_on_helper),
        static_cast<unsigned long long>(s.eyes_taken_back));
  std::string why;
  for (int i = 1; i < kDaemonRejections; ++i)
    if (s.rejections[i] > 0)
      why += fmt::format("{}{} {}", why.empty() ? "" : ", ", toString(static_cast<Rejection>(i)),
                         s.rejections[i]);
  if (!why.empty()) std::printf("  not tracking   vision rejected: %s\n", why.c_str());
  std::printf("  published      shm %llu, udp %llu (errors %llu), igtl %llu (queue full %llu)\n",
              static_cast<unsigned long long>(s.shm_published),
              static_cast<unsigned long long>(s.udp_sent),
              static_cast<unsigned long long>(s.udp_errors),
              static_cast<unsigned long long>(s.igtl_published),
              static_cast<unsigned long long>(s.igtl_queue_full));
  std::printf("%s", d.igtlSummary().c_str());
  std::printf("%s", d.source().summary().c_str());
  std::printf("  keyframes      %llu handed off, %llu received\n",
              static_cast<unsigned long long>(s.keyframes_sent),
              static_cast<unsigned long long>(s.keyframes_received));
  if (s.optimising) {
    std::printf(
        "  windows        %llu solved of %llu (%llu discarded); solve p50 %.1f, p99 %.1f, max "
        "%.1f ms\n",
        static_cast<unsigned long long>(s.windows_solved),
        static_cast<unsigned long long>(s.windows),
        static_cast<unsigned long long>(s.windows_discarded), s.solve_median_ms, s.solve_p99_ms,
        s.solve_max_ms);
    std::printf("  corrections    %llu applied, largest %.3f mm, %.3f deg; samples dropped %llu\n",
                static_cast<unsigned long long>(s.corrections_applied), s.largest_correction_mm,
                s.largest_correction_deg,
                static_cast<unsigned long long>(s.optimiser_samples_dropped));
    for (size_t b = 0; b < s.gyro_bias.size(); ++b)
      std::printf("  gyro bias      board %zu: %.4f %.4f %.4f deg/s\n", b,
                  s.gyro_bias[b].x() * 180 / M_PI, s.gyro_bias[b].y() * 180 / M_PI,
                  s.gyro_bias[b].z() * 180 / M_PI);
  }
  if (a.poses > 0) {
    std::printf(
        "  accuracy       %zu poses vs ground truth%s: ATE %.2f mm, rotation %.3f deg, "
        "tracked %.3f, worst tracking %.2f mm\n",
        a.poses, a.aligned_first_pose ? " (vision only: first pose aligned)" : "", a.ate_rmse_mm,
        a.rot_rmse_deg, static_cast<double>(a.tracked) / static_cast<double>(a.poses),
        a.max_tracking_err_mm);
  }
  std::fflush(stdout);
}

const char* signalName(int sig) { return sig == SIGINT ? "SIGINT" : "SIGTERM"; }

// Why the trajectory cannot be written to `path` at exit ("" if it can). It is written as
// path.partial and renamed, so its directory must exist and be writable and it must not be a
// directory itself: found out before the run, not after it.
std::string unwritableTrajectory(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::is_directory(path, ec)) return path + ": is a directory";
  const fs::path parent = fs::path(path).parent_path();
  const std::string dir = parent.empty() ? "." : parent.string();
  if (!fs::is_directory(dir, ec)) return path + ": directory " + dir + " does not exist";
  if (access(dir.c_str(), W_OK | X_OK) != 0)
    return path + ": directory " + dir + " is not writable (" + std::strerror(errno) + ")";
  return {};
}

// The trajectory at exit; false if it could not be written (Daemon::writeTrajectory leaves
// nothing behind then).
bool writeTrajectoryFile(const Daemon& daemon, const std::string& path) {
  try {
    daemon.writeTrajectory(path);
  } catch (const std::exception& e) {
    spdlog::error("{}; no trajectory written", e.what());
    return false;
  }
  spdlog::info("trajectory written to {}", path);
  return true;
}

// SIGTERM/SIGINT while trocard starts. The main thread is busy then (the simulator renders
// its clip, up to a minute at 1080p under load; the emulated cameras load their sequence; a
// replay reads its ground truth), so this thread takes them and asks that step to stop at its
// next frame or row (startupStopRequested; Cancelled). The signals stay blocked in every
// thread, as runUntilStopped expects; SIGHUP stays pending for it.
class StartupStopWatcher {
 public:
  StartupStopWatcher() : thread_([this] { watch(); }) {}
  ~StartupStopWatcher() { finish(); }
  /// Stops watching; the signal taken (0: none).
  int finish() {
    done_ = true;
    if (thread_.joinable()) thread_.join();
    return signal_;
  }

 private:
  void watch() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    while (!done_) {
      timespec timeout{0, 50'000'000};
      const int sig = sigtimedwait(&set, nullptr, &timeout);
      if (sig == SIGTERM || sig == SIGINT) {
        signal_ = sig;
        startupStopRequested().store(true);
        return;
      }
    }
  }

  std::atomic<bool> done_{false};
  std::atomic<int> signal_{0};
  std::thread thread_;  // last: it runs once the flags exist
};

// The main thread's job while trocard runs: signals (SIGTERM/SIGINT stop, SIGHUP reloads),
// READY=1, WATCHDOG=1 while every thread's heartbeat is fresh, STATUS= every 5 s; returns when
// it is time to stop (a signal, run.seconds, or a finite source's end).
void runUntilStopped(Daemon& daemon, const DaemonConfig& config, const std::string& config_path,
                     const sigset_t& set) {
  uint64_t watchdog_usec = 0;
  const bool watchdog = sd_watchdog_enabled(0, &watchdog_usec) > 0;
  const int64_t t0 = monotonicNs();
  int64_t next_status = t0;
  bool ready = false;
  for (;;) {
    timespec timeout{0, 200'000'000};
    siginfo_t info;
    const int sig = sigtimedwait(&set, &info, &timeout);
    if (sig == SIGTERM || sig == SIGINT) {
      spdlog::info("{}: stopping", strsignal(sig));
      break;
    }
    if (sig == SIGHUP) {
      sd_notify(0, "RELOADING=1");
      if (config_path.empty()) {
        spdlog::info("SIGHUP: no configuration file to reload");
      } else {
        try {
          for (const std::string& k : daemon.reload(loadDaemonConfig(config_path)))
            spdlog::warn("SIGHUP: {} changed; it takes effect at the next restart", k);
          spdlog::info("SIGHUP: configuration reloaded");
        } catch (const std::exception& e) {
          spdlog::error("SIGHUP: {}; keeping the running configuration", e.what());
        }
      }
      sd_notify(0, "READY=1");
    }
    const int64_t now = monotonicNs();
    if (!ready && daemon.streaming()) {
      ready = true;
      sd_notify(0, "READY=1");
      const std::string h = daemon.source().health();
      spdlog::info("ready ({}, variant {}){}", daemon.source().describe(),
                   toString(daemon.variant()), h.empty() ? "" : "; " + h);
    }
    // The watchdog is fed only while every thread shows it is alive.
    std::string stale;
    if (watchdog) {
      if (daemon.healthy(static_cast<int64_t>(watchdog_usec) * 500, &stale)) {
        sd_notify(0, "WATCHDOG=1");
      } else {
        spdlog::warn("{} thread stalled: withholding the watchdog", stale);
      }
    }
    if (now >= next_status) {
      const std::string line = daemon.statusLine();
      sd_notifyf(0, "STATUS=%s", line.c_str());
      if (now > t0) spdlog::info("{}", line);
      next_status = now + 5'000'000'000;
    }
    if (config.run.seconds > 0 && now - t0 >= static_cast<int64_t>(config.run.seconds * 1e9)) break;
    if (daemon.finished()) {
      spdlog::info("source finished");
      break;
    }
  }
}

struct Args {
  std::string config_path, check_path, trajectory;
  bool check = false;
  double seconds = -1;
};

// The command line; exits 2 (usage) on a bad one, 0 after --help.
Args parseArgs(int argc, char** argv) {
  Args r;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "trocard: %s needs a value\n%s", a.c_str(), kUsage);
        std::exit(2);
      }
      return argv[++i];
    };
    // An empty path is a mistake (an unset variable in a unit), not "no file": the defaults
    // would start the real daemon.
    const auto path = [&]() {
      std::string v = value();
      if (v.empty()) {
        std::fprintf(stderr, "trocard: %s: empty path (expected a configuration file)\n",
                     a.c_str());
        std::exit(2);
      }
      return v;
    };
    if (a == "--config") {
      r.config_path = path();
    } else if (a == "--check-config") {
      r.check_path = path();
      r.check = true;
    } else if (a == "--seconds") {
      char* end = nullptr;
      const std::string v = value();
      r.seconds = std::strtod(v.c_str(), &end);
      if (!end || *end || r.seconds < 0) {
        std::fprintf(stderr, "trocard: --seconds: expected a number >= 0, got '%s'\n", v.c_str());
        std::exit(2);
      }
    } else if (a == "--trajectory") {
      r.trajectory = value();
    } else if (a == "-h" || a == "--help") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    } else {
      std::fprintf(stderr, "trocard: unknown argument '%s'\n%s", a.c_str(), kUsage);
      std::exit(2);
    }
  }
  return r;
}

// The configuration to run, or an exit code: 0 after --check-config passed, 2 for a bad
// --trajectory, 78 for a bad file (its trajectory path included).
int loadConfig(const Args& args, DaemonConfig* config) {
  try {
    if (args.check || !args.config_path.empty())
      *config = loadDaemonConfig(args.check ? args.check_path : args.config_path);
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "trocard: %s\n", e.what());
    return kExitConfig;
  } catch (const InputError& e) {
    std::fprintf(stderr, "trocard: %s\n", e.what());
    return kExitConfig;
  }
  // The file's trajectory, unless the command line replaces it.
  if (!config->run.trajectory.empty() && (args.check || args.trajectory.empty())) {
    const std::string why = unwritableTrajectory(config->run.trajectory);
    if (!why.empty()) {
      std::fprintf(stderr, "trocard: %s: run.trajectory: %s\n", config->path.c_str(), why.c_str());
      return kExitConfig;
    }
  }
  if (args.check) {
    std::printf("%s: configuration is valid\n", args.check_path.c_str());
    return 0;
  }
  if (!args.trajectory.empty()) {
    const std::string why = unwritableTrajectory(args.trajectory);
    if (!why.empty()) {
      std::fprintf(stderr, "trocard: --trajectory: %s\n", why.c_str());
      return 2;
    }
    config->run.trajectory = args.trajectory;
  }
  if (args.seconds >= 0) config->run.seconds = args.seconds;
  return -1;
}

// Builds and starts the daemon, or gives the exit code: 0 when a stop request came during
// start-up, 78 for bad input, 1 for any other failure. *stopped: a stop request came after
// the daemon was built (it runs, and is to be stopped at once).
int startDaemon(const DaemonConfig& config, std::unique_ptr<Daemon>* daemon, bool* stopped) {
  StartupStopWatcher watcher;
  try {
    *daemon = std::make_unique<Daemon>(config);
    // After the simulator's clip and the pools exist, before any thread runs.
    if (config.threads.mlockall) {
      std::string why;
      if (!lockAllMemory(&why)) spdlog::warn("{}; pages may fault on the real-time path", why);
    }
    (*daemon)->start();
  } catch (const Cancelled& e) {  // a render or a load, abandoned at its next frame
    spdlog::info("{} during start-up: stopping ({})", signalName(watcher.finish()), e.what());
    return 0;
  } catch (const InputError& e) {
    spdlog::error("{}", e.what());
    return kExitConfig;
  } catch (const std::exception& e) {
    spdlog::error("cannot start: {}", e.what());
    return 1;
  }
  const int sig = watcher.finish();
  if (sig != 0) spdlog::info("{} during start-up: stopping", signalName(sig));
  *stopped = sig != 0;
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  const Args args = parseArgs(argc, argv);
  setupLogging();
  DaemonConfig config;
  if (const int code = loadConfig(args, &config); code >= 0) return code;
  spdlog::set_level(spdlog::level::from_str(config.log_level));

  // Signals are taken synchronously (the start-up watcher, then runUntilStopped); every other
  // thread inherits the mask.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);

  std::unique_ptr<Daemon> daemon;
  bool stopped = false;
  if (const int code = startDaemon(config, &daemon, &stopped); code >= 0) return code;
  if (!stopped) runUntilStopped(*daemon, config, args.config_path, set);
  sd_notify(0, "STOPPING=1");
  daemon->stop();
  const bool written =
      config.run.trajectory.empty() || writeTrajectoryFile(*daemon, config.run.trajectory);
  if (config.run.summary) printSummary(*daemon);
  return written ? 0 : 1;
}
